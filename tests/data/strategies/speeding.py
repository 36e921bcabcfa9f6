"""Asks for far more than the contest allows, with states and a done flag from params."""

from tb_explore import Twist


class Speeder:
    name = "speeder"

    def __init__(self, ctx):
        self.v = float(ctx.params.get("v", 2.0))
        self.w = float(ctx.params.get("w", 5.0))
        self.stop_at = float(ctx.params.get("stop_at", 1e9))
        self.done = False
        self.state = "fast"
        self.closed = False
        self.draws = ctx.rng.random(3)

    def step(self, obs):
        self.state = "fast" if int(obs.stamp) % 4 < 2 else "turning"
        if obs.stamp >= self.stop_at:
            self.done = True
        return Twist.from_vw(self.v, self.w if self.state == "turning" else 0.0)

    def close(self):
        self.closed = True
