"""The plant protocol checker: one deliberately broken plant per rule, each caught by id."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.plants.checks import RULES, Violation, check_plant, plant_violations

DOCS = Path(__file__).resolve().parents[1] / "docs" / "plants.md"

A = np.array([[1.0, 0.1], [0.0, 0.9]])
B = np.array([0.0, 0.1])


class Good:
    """A minimal hand-written plant that follows every rule: x' = sat(A x + B u)."""

    def __init__(self) -> None:
        self._lo, self._hi = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
        self._ulo, self._uhi = np.array([-1.0]), np.array([1.0])
        self._x = np.zeros(2)
        self.closed = 0

    @property
    def dt(self) -> Any:
        return 0.1

    @property
    def state_bounds(self) -> Any:
        return self._lo.copy(), self._hi.copy()

    @property
    def input_bounds(self) -> Any:
        return self._ulo.copy(), self._uhi.copy()

    def _check(self, name: str, v: Any, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if v.shape != lo.shape or not np.all(np.isfinite(v)) or np.any((v < lo) | (v > hi)):
            raise InvalidParameterError(f"{name}: expected a value in the box, got {v}")
        return v

    def reset(self, x0: Any) -> np.ndarray:
        self._x = self._check("x0", x0, self._lo, self._hi).copy()
        return self._x.copy()

    def next_state(self, u: np.ndarray) -> np.ndarray:
        return np.clip(A @ self._x + B * u[0], self._lo, self._hi)

    def step(self, u: Any) -> np.ndarray:
        u = self._check("u", u, self._ulo, self._uhi)
        self._x = self.next_state(u)
        return self._x.copy()

    def close(self) -> None:
        self.closed += 1

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class IntDt(Good):
    dt = 1  # type: ignore[assignment]


class NegativeDt(Good):
    dt = -0.1  # type: ignore[assignment]


class TwoDimBounds(Good):
    @property
    def state_bounds(self) -> Any:
        return self._lo[None, :], self._hi[None, :]


class InvertedInputBounds(Good):
    @property
    def input_bounds(self) -> Any:
        return self._uhi.copy(), self._ulo.copy()


class IgnoresX0(Good):
    def reset(self, x0: Any) -> np.ndarray:
        super().reset(x0)
        self._x = np.zeros(2)
        return self._x.copy()


class ReturnsBuffer(Good):
    def step(self, u: Any) -> np.ndarray:
        u = self._check("u", u, self._ulo, self._uhi)
        self._x[:] = self.next_state(u)
        return self._x                      # the internal buffer: the caller can corrupt it


class ResetReturnsBuffer(Good):
    def reset(self, x0: Any) -> np.ndarray:
        super().reset(x0)
        return self._x


class ColumnState(Good):
    def step(self, u: Any) -> np.ndarray:
        return super().step(u)[:, None]


class NoSaturation(Good):
    def next_state(self, u: np.ndarray) -> np.ndarray:
        return A @ self._x + B * u[0] + np.array([0.0, 0.5])  # drifts out of the box


class ClipsInput(Good):
    def step(self, u: Any) -> np.ndarray:
        return super().step(np.clip(np.asarray(u, dtype=float), -1.0, 1.0))


class PlainValueError(Good):
    def step(self, u: Any) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (1,) or not np.isfinite(u).all() or abs(u[0]) > 1:
            raise ValueError("bad u")
        return super().step(u)


class Noisy(Good):
    def __init__(self) -> None:
        super().__init__()
        self._rng = np.random.default_rng(7)  # never re-seeded by reset

    def next_state(self, u: np.ndarray) -> np.ndarray:
        return np.clip(super().next_state(u) + 1e-3 * self._rng.standard_normal(2),
                       self._lo, self._hi)


class CloseTwiceFails(Good):
    def close(self) -> None:
        if self.closed:
            raise RuntimeError("already closed")
        self.closed += 1


class NaNState(Good):
    def next_state(self, u: np.ndarray) -> np.ndarray:
        x = super().next_state(u)
        return np.full(2, np.nan) if u[0] == 1.0 else x   # blows up at full input


class AcceptsAnyX0(Good):
    def reset(self, x0: Any) -> np.ndarray:
        self._x = np.zeros(2)
        self._x[:] = np.resize(np.nan_to_num(np.asarray(x0, dtype=float)), 2)
        self._x = np.clip(self._x, self._lo, self._hi)
        return self._x.copy()


class IntegerState(Good):
    def step(self, u: Any) -> np.ndarray:
        return super().step(u).astype(int)


class EnterReturnsOther(Good):
    def __enter__(self) -> Any:
        return object()


class NoClose:
    dt = 0.1


BROKEN = [
    (IntDt, "dt"),
    (NegativeDt, "dt"),
    (TwoDimBounds, "state-bounds"),
    (InvertedInputBounds, "input-bounds"),
    (IgnoresX0, "reset-uses-x0"),
    (ReturnsBuffer, "step-returns-copy"),
    (ResetReturnsBuffer, "reset-returns-copy"),
    (ColumnState, "step-returns-state"),
    (IntegerState, "step-returns-state"),
    (NoSaturation, "step-in-box"),
    (ClipsInput, "step-rejects-bad-u"),
    (PlainValueError, "error-types"),
    (Noisy, "deterministic"),
    (CloseTwiceFails, "close-idempotent"),
    (NaNState, "step-finite"),
    (AcceptsAnyX0, "reset-rejects-bad-x0"),
    (EnterReturnsOther, "context-manager"),
    (NoClose, "protocol"),
]


def test_the_reference_plant_conforms() -> None:
    assert plant_violations(Good(), close=True) == []
    check_plant(Good(), rng=np.random.default_rng(3), steps=5, close=True)


@pytest.mark.parametrize(("cls", "rule"), BROKEN, ids=[c.__name__ for c, _ in BROKEN])
def test_each_broken_plant_is_named_by_its_rule(cls: type, rule: str) -> None:
    found = plant_violations(cls(), close=True)
    assert rule in {v.rule for v in found}
    # one broken rule in the plant: only that rule (and, for a plant that cannot be
    # stepped at all, nothing that needs stepping) is reported
    assert all(v.rule == rule for v in found), [str(v) for v in found]
    with pytest.raises(InvalidParameterError) as info:
        check_plant(cls(), close=True)
    anchor = RULES[rule][0]
    assert f"[{rule}] " in str(info.value)
    assert f"(docs/plants.md#{anchor})" in str(info.value)
    assert [v.rule for v in info.value.violations] == [v.rule for v in found]


def test_plain_value_error_gets_advice_not_a_traceback() -> None:
    (v,) = plant_violations(PlainValueError())
    assert "ValueError: bad u" in v.message
    assert "raise lqrl.InvalidParameterError" in v.message


def test_every_violated_rule_is_reported_at_once() -> None:
    class Several(IntDt, ClipsInput, NoSaturation):
        pass

    found = plant_violations(Several())
    assert {v.rule for v in found} == {"dt", "step-in-box", "step-rejects-bad-u"}
    with pytest.raises(InvalidParameterError) as info:
        check_plant(Several())
    lines = str(info.value).splitlines()
    assert lines[0].startswith("plant: expected a plant that honours the plant protocol")
    assert "3 rule(s)" in lines[0]
    assert len(lines) == 4 and all(re.match(r"  \[[a-z0-9-]+\] .* \(docs/plants\.md#", ln)
                                       for ln in lines[1:])


def test_violation_renders_rule_message_and_section() -> None:
    v = Violation("step-returns-copy", "step() must return a new array", "docs/plants.md#step")
    assert str(v) == "[step-returns-copy] step() must return a new array (docs/plants.md#step)"


def test_check_leaves_the_plant_open_unless_asked() -> None:
    plant = Good()
    check_plant(plant)
    assert plant.closed == 0
    check_plant(plant, close=True)
    assert plant.closed == 3       # the with block, then close() twice


def test_lqrl_plants_conform(problem: lqrl.Problem) -> None:
    assert plant_violations(problem.plant(), close=True) == []


def test_a_plant_failure_in_a_valid_step_is_reported() -> None:
    class Fails(Good):
        def step(self, u: Any) -> np.ndarray:
            raise PlantError("solver diverged")

    found = {v.rule: v for v in plant_violations(Fails())}
    assert "accepts-valid" in found and "solver diverged" in found["accepts-valid"].message


@pytest.mark.parametrize(("kw", "name"), [({"steps": 0}, "steps"), ({"rng": -1}, "rng")])
def test_checker_arguments_are_validated(kw: dict, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=f"^{name}: expected"):
        plant_violations(Good(), **kw)


def _doc_anchors() -> set[str]:
    return set(re.findall(r'<a id="([a-z0-9-]+)"></a>', DOCS.read_text(encoding="utf-8")))


def test_every_rule_points_to_a_section_of_the_docs() -> None:
    anchors = _doc_anchors()
    text = DOCS.read_text(encoding="utf-8")
    for rule, (anchor, _) in RULES.items():
        assert anchor in anchors, anchor
        assert f"`{rule}`" in text, f"rule {rule} is not documented"
