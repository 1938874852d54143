"""The bench's timing in turns: every arm once per round, medians per arm."""

from avoidopt.experiments.bench import in_turns


def test_in_turns_runs_every_arm_once_a_round():
    order: list[str] = []
    seconds = {"a": iter([3.0, 1.0, 2.0]), "b": iter([10.0, 30.0, 20.0])}

    def arm(name: str):
        def once() -> float:
            order.append(name)
            return next(seconds[name])
        return once

    med = in_turns({"a": arm("a"), "b": arm("b")}, 3)
    assert order == ["a", "b", "a", "b", "a", "b"]
    assert med == {"a": 2.0, "b": 20.0}
