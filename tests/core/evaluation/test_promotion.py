"""The promotion rule: within tolerance passes; worse overall or in a major behaviour fails with the
comparison named; NaN never passes; dropping a model the stable bundle has never passes."""

import math

from core.evaluation.promotion import PromotionConfig, compare

CFG = PromotionConfig()


def _metrics(ade: float, fde: float, turn_ade: float | None = None, turn_count: int = 50) -> dict:
    row = {"horizon_s": 3.0, "count": 200, "ade_m": ade, "fde_m": fde}
    out = {"overall": [row]}
    if turn_ade is not None:
        out["by_behaviour"] = {"turn_left": [{"horizon_s": 3.0, "count": turn_count, "ade_m": turn_ade,
                                              "fde_m": 2 * turn_ade}]}
    return out


def test_no_worse_within_tolerance_is_promoted():
    d = compare({"lstm": _metrics(1.04, 2.08)}, {"lstm": _metrics(1.0, 2.0)}, CFG)
    assert d.promote and d.compared == 2


def test_worse_overall_or_in_a_major_behaviour_is_kept_with_the_comparison_named():
    d = compare({"lstm": _metrics(1.2, 2.0)}, {"lstm": _metrics(1.0, 2.0)}, CFG)
    assert not d.promote and "lstm overall 3 s ADE 1.200" in d.reason
    d = compare({"lstm": _metrics(1.0, 2.0, turn_ade=3.0)}, {"lstm": _metrics(1.0, 2.0, turn_ade=1.0)}, CFG)
    assert not d.promote and "turn_left" in d.reason
    # A rare behaviour (fewer windows than min_behaviour_count) does not decide.
    d = compare({"lstm": _metrics(1.0, 2.0, turn_ade=3.0, turn_count=5)},
                {"lstm": _metrics(1.0, 2.0, turn_ade=1.0, turn_count=5)}, CFG)
    assert d.promote


def test_nan_never_passes():
    assert not compare({"lstm": _metrics(math.nan, 2.0)}, {"lstm": _metrics(1.0, 2.0)}, CFG).promote
    assert not compare({"lstm": _metrics(50.0, 90.0)}, {"lstm": _metrics(math.nan, 2.0)}, CFG).promote


def test_a_bundle_that_drops_a_model_of_the_stable_one_is_not_promoted():
    d = compare({"kalman": _metrics(1.0, 2.0)}, {"kalman": _metrics(1.0, 2.0), "lstm": _metrics(1.0, 2.0)}, CFG)
    assert not d.promote and "lacks trajectory model(s) lstm" in d.reason


def _typed(ade: float, fde: float) -> dict:
    row = {"horizon_s": 3.0, "count": 200, "ade_m": ade, "fde_m": fde}
    return {"overall": [row], "by_type": {"vehicle": [row]}}


def test_a_dispatch_to_a_worse_model_is_kept_although_every_model_is_as_good():
    from core.onboard.dispatch import DispatchConfig, served

    metrics = {"scene": _typed(1.1, 2.8), "constant_velocity": _typed(1.6, 4.3)}
    default = DispatchConfig().ranked(metrics)[0].as_dict()
    every_cv = {role: ["constant_velocity"] for role in default}
    stable = served(default, metrics)
    assert stable["vehicle_normal"]["model"] == "scene" and stable["vehicle_ignore"]["model"] == "constant_velocity"
    # The same models on the same rows: only the dispatch differs.
    d = compare(metrics, metrics, CFG, served(every_cv, metrics), stable)
    assert not d.promote
    assert "dispatch vehicle_caution runs constant_velocity: 3 s ADE 1.600 m" in d.reason
    assert "stable runs scene" in d.reason
    d = compare(metrics, metrics, CFG, served(default, metrics), stable)
    assert d.promote and "each role's dispatched model" in d.reason
