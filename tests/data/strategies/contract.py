"""Strategies that break the contract in the ways a user might."""


class ReturnsTuple:
    def __init__(self, ctx):
        pass

    def step(self, obs):
        return (0.1, 0.0)


class NoContext:
    def __init__(self):
        pass

    def step(self, obs):
        return None


class FailsToBuild:
    def __init__(self, ctx):
        self.gain = ctx.params["gain"]

    def step(self, obs):
        return None


class NoStep:
    def __init__(self, ctx):
        pass


not_a_class = 3
