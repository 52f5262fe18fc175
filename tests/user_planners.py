"""Planners for tests of `planners.base.load_planner` (imported as ``user_planners:...``)."""

from planners.library import Plan, realise


class TwoPlans:
    def __init__(self, scenario):
        self.scenario = scenario

    def propose(self, window, ego, road, limits):
        return [realise(Plan.of("keep"), ego, road, limits), realise(Plan.of("decelerate", accel_mps2=-1.0), ego, road, limits)]


class NoPropose:
    def __init__(self, scenario):
        pass


class WrongSignature:
    def __init__(self, scenario):
        pass

    def propose(self, window):
        return []


class WrongSixth:
    def __init__(self, scenario):
        pass

    def propose(self, window, ego, road, limits, scene):
        return []


class TrafficAware:
    """Takes the optional ``traffic`` keyword (`planners.base.Planner`)."""

    def __init__(self, scenario):
        pass

    def propose(self, window, ego, road, limits, traffic=None):
        return [realise(Plan.of("keep"), ego, road, limits, traffic=traffic)]


class ReturnsJunk:
    def __init__(self, scenario):
        pass

    def propose(self, window, ego, road, limits):
        return ["keep"]
