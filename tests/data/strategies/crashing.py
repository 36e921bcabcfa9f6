"""A strategy with a bug: it raises on its 30th tick."""

from tb_explore import Twist


class Crashes:
    def __init__(self, ctx):
        self.ticks = 0
        self.state = "counting"

    def step(self, obs):
        self.ticks += 1
        if self.ticks == 30:
            return self.broken_helper()
        return Twist.from_vw(0.1, 0.0)

    def broken_helper(self):
        raise ZeroDivisionError("the user's own bug")
