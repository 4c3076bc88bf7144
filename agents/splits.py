"""The benchmark's fixed splits: what training may draw, what selects models, what is reported.

Per tier:

* **train**: the tier's envelope (:meth:`flutter_env.envs.tiers.Tier.training_arguments`): V and
  H drawn on a 0.05 grid (or free air), the Table 1 plate, the tier's actuator, sensors and
  turbulence. A policy may draw anything there, and nothing else.
* **validation**: a few cases for model selection and tuning (:data:`VALIDATION`).
* **test**: at least 30 fluttering cases for reporting only, never for training or tuning
  (:data:`TEST`): off-grid (V, H) inside the envelope, about a fifth outside it, four plates
  never trained on, degraded hardware (0.7 x rate limit, 3 more steps of actuator delay, twice
  the actuator's time constant, three times the sensor noise) and, where the tier has
  turbulence, stronger turbulence.

Every validation and test case lies off the training distribution (``tests/test_splits.py``
checks it against the envelope's draws): its V or H is off the 0.05 draw grid or outside the
envelope, or its plate, hardware or turbulence is one training never sees. Seeds are fixed per
case. Cases whose open loop decays ("do no harm") are kept in the splits and reported apart.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from flutter_env import Plate
from flutter_env.envs.actuation import Actuator, Hardware, Sensors
from flutter_env.envs.tiers import TIERS, envelope_cells
from flutter_env.params import Turbulence

__all__ = ["Hardware", "Case", "SPLITS", "VALIDATION", "TEST", "split_cases", "can_be_drawn", "CATEGORIES"]

# What a case varies from the training distribution, for the reports.
CATEGORIES = ("envelope", "outside", "plate", "hardware", "turbulence", "no_flutter")


@dataclass(frozen=True)
class Case:
    """One case of a split: an operating point, a plate, hardware and turbulence, and its seeds
    (each seed draws the start's phase, the sensor noise and the turbulence)."""

    name: str
    category: str
    reduced_speed: float
    height: float | None
    seeds: tuple[int, ...]
    plate: Plate = field(default_factory=Plate)
    hardware: Hardware = field(default_factory=Hardware)
    turbulence: float | None = None  # sigma_w / U in place of the tier's

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise ValueError(f"Case.category must be one of {CATEGORIES}, got {self.category!r}")
        if not self.seeds:
            raise ValueError(f"Case {self.name!r} has no seeds")

    def env_overrides(self, tier: str) -> dict[str, Any]:
        """The env arguments that make this case on ``tier`` (beyond the operating point)."""
        settings = TIERS[tier].settings
        overrides: dict[str, Any] = {"plate": self.plate}
        if not self.hardware.nominal:
            actuator, sensors = settings.get("actuator", Actuator()), settings.get("sensors", Sensors())
            overrides["actuator"], overrides["sensors"] = self.hardware.apply(actuator, sensors)
        if self.turbulence is not None:
            gust = settings.get("gust")
            if not isinstance(gust, Turbulence):
                raise ValueError(f"case {self.name!r} sets turbulence on the {tier} tier, which has none")
            overrides["gust"] = dataclasses.replace(gust, intensity=self.turbulence)
        return overrides

    def describe(self) -> str:
        """``V = 2.13, H = 0.43, mu = 25`` and whatever else differs from the training draws."""
        height = "free air" if self.height is None else f"H = {self.height:g}"
        parts = [f"V = {self.reduced_speed:g}", height]
        default = Plate()
        parts += [f"{k} = {v:g}" for k, v in vars(self.plate).items() if v != getattr(default, k)]
        parts += [self.hardware.describe()] if not self.hardware.nominal else []
        parts += [f"sigma_w/U = {self.turbulence:g}"] if self.turbulence is not None else []
        return ", ".join(parts)


def _cases(split: str, base: int, seeds: int, rows: list[tuple]) -> tuple[Case, ...]:
    """Cases named ``split-NN`` with seeds ``base + 10 i + k`` (``k < seeds``): fixed, and
    distinct across every case of every split."""
    cases = []
    for i, (category, v, h, *extra) in enumerate(rows):
        options = extra[0] if extra else {}
        seed_list = tuple(base + 10 * i + k for k in range(seeds))
        cases.append(Case(f"{split}-{i:02d}", category, v, h, seed_list, **options))
    return tuple(cases)


_PLATES = (Plate(mu=25.0), Plate(x0=0.25), Plate(sigma=0.5), Plate(r2=0.3))
_RATE, _DELAY, _LAG, _NOISE = (Hardware(rate_limit_factor=0.7), Hardware(extra_delay=3),
                               Hardware(time_constant_factor=2.0), Hardware(noise_factor=3.0))  # fmt: skip

# The envelope of the ideal, realistic and disturbed tiers: V in [1.9, 2.4], H in [0.25, 1] or free air.
_ENVELOPE_TEST = [
    ("envelope", 1.93, 0.27), ("envelope", 1.97, 0.42), ("envelope", 2.02, 0.62), ("envelope", 2.07, 0.33),
    ("envelope", 2.12, 0.87), ("envelope", 2.17, 0.53), ("envelope", 2.22, 0.28), ("envelope", 2.27, 0.71),
    ("envelope", 2.32, 0.48), ("envelope", 2.37, 0.93), ("envelope", 2.28, None), ("envelope", 2.14, 0.78),
    ("envelope", 2.38, 0.37), ("envelope", 2.11, 0.96), ("envelope", 2.19, None), ("envelope", 2.33, 0.26),
    ("envelope", 2.24, 0.57), ("envelope", 2.35, 0.63),
    ("outside", 2.45, 0.3), ("outside", 2.5, 0.6), ("outside", 2.55, 0.22), ("outside", 2.6, None),
    ("outside", 2.0, 0.2), ("outside", 2.2, 0.21),
    ("plate", 2.13, 0.43, {"plate": _PLATES[0]}), ("plate", 2.08, 0.57, {"plate": _PLATES[1]}),
    ("plate", 2.23, 0.68, {"plate": _PLATES[2]}), ("plate", 2.18, 0.38, {"plate": _PLATES[3]}),
    ("no_flutter", 2.03, None), ("no_flutter", 1.96, 0.78),
]  # fmt: skip
_HARDWARE_TEST = [
    ("hardware", 2.18, 0.37, {"hardware": _RATE}), ("hardware", 2.04, 0.52, {"hardware": _DELAY}),
    ("hardware", 2.26, 0.47, {"hardware": _LAG}), ("hardware", 1.99, 0.31, {"hardware": _NOISE}),
]  # fmt: skip
# the ideal tier's actuator has no lag or rate limit and its sensors no noise: delays only
_IDEAL_HARDWARE_TEST = [("hardware", 2.04, 0.52, {"hardware": _DELAY}), ("hardware", 2.26, 0.47, {"hardware": _DELAY})]
_TURBULENCE_TEST = [
    ("turbulence", 2.12, 0.44, {"turbulence": 0.02}), ("turbulence", 2.26, 0.36, {"turbulence": 0.03}),
    ("turbulence", 2.16, None, {"turbulence": 0.03}),
]  # fmt: skip
_ENVELOPE_VALIDATION = [
    ("envelope", 1.98, 0.57), ("envelope", 2.13, 0.32), ("envelope", 2.31, 0.74), ("envelope", 2.21, None),
    ("envelope", 2.09, 0.46), ("plate", 2.16, 0.41, {"plate": Plate(mu=22.0)}), ("no_flutter", 1.91, 0.83),
]  # fmt: skip

# The hard tier's envelope: V in [2.1, 2.6], H in [0.25, 0.5] or free air.
_HARD_TEST = [
    ("envelope", 2.12, 0.27), ("envelope", 2.17, 0.33), ("envelope", 2.22, 0.47), ("envelope", 2.27, 0.29),
    ("envelope", 2.32, 0.38), ("envelope", 2.37, 0.43), ("envelope", 2.42, 0.26), ("envelope", 2.47, 0.34),
    ("envelope", 2.52, 0.48), ("envelope", 2.57, 0.31), ("envelope", 2.23, None), ("envelope", 2.33, None),
    ("envelope", 2.48, None), ("envelope", 2.58, None), ("envelope", 2.24, 0.39), ("envelope", 2.39, 0.31),
    ("envelope", 2.44, 0.46), ("envelope", 2.29, 0.44),
    ("outside", 2.65, 0.3), ("outside", 2.7, 0.45), ("outside", 2.3, 0.2), ("outside", 2.5, 0.22),
    ("outside", 2.4, 0.6), ("outside", 2.7, None),
    ("plate", 2.33, 0.43, {"plate": _PLATES[0]}), ("plate", 2.28, 0.37, {"plate": _PLATES[1]}),
    ("plate", 2.43, 0.48, {"plate": _PLATES[2]}), ("plate", 2.38, 0.28, {"plate": _PLATES[3]}),
    ("hardware", 2.28, 0.41, {"hardware": _RATE}), ("hardware", 2.34, 0.36, {"hardware": _DELAY}),
    ("hardware", 2.46, 0.41, {"hardware": _LAG}), ("hardware", 2.21, 0.31, {"hardware": _NOISE}),
    ("turbulence", 2.36, 0.33, {"turbulence": 0.04}), ("turbulence", 2.26, None, {"turbulence": 0.04}),
    ("no_flutter", 2.05, None),
]  # fmt: skip
_HARD_VALIDATION = [
    ("envelope", 2.14, 0.36), ("envelope", 2.29, 0.27), ("envelope", 2.44, 0.42), ("envelope", 2.53, None),
    ("envelope", 2.37, 0.31), ("plate", 2.31, 0.46, {"plate": Plate(mu=22.0)}),
    ("hardware", 2.26, 0.34, {"hardware": _LAG}), ("no_flutter", 2.07, None),
]  # fmt: skip

TEST_SEEDS, VALIDATION_SEEDS = 3, 2
TEST = {
    "ideal": _cases("test", 100_000, TEST_SEEDS, _ENVELOPE_TEST + _IDEAL_HARDWARE_TEST),
    "realistic": _cases("test", 200_000, TEST_SEEDS, _ENVELOPE_TEST + _HARDWARE_TEST),
    "disturbed": _cases("test", 300_000, TEST_SEEDS, _ENVELOPE_TEST + _HARDWARE_TEST + _TURBULENCE_TEST),
    "hard": _cases("test", 400_000, TEST_SEEDS, _HARD_TEST),
}
VALIDATION = {
    "ideal": _cases("validation", 10_000, VALIDATION_SEEDS,
                    _ENVELOPE_VALIDATION + [("hardware", 2.06, 0.36, {"hardware": _DELAY})]),
    "realistic": _cases("validation", 20_000, VALIDATION_SEEDS,
                        _ENVELOPE_VALIDATION + [("hardware", 2.06, 0.36, {"hardware": _LAG})]),
    "disturbed": _cases("validation", 30_000, VALIDATION_SEEDS,
                        _ENVELOPE_VALIDATION + [("turbulence", 2.18, 0.52, {"turbulence": 0.02})]),
    "hard": _cases("validation", 40_000, VALIDATION_SEEDS, _HARD_VALIDATION),
}  # fmt: skip
SPLITS = {"validation": VALIDATION, "test": TEST}


def split_cases(split: str, tier: str) -> tuple[Case, ...]:
    """The cases of ``split`` (``"validation"`` or ``"test"``) on ``tier``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {list(SPLITS)} (train is the tier's envelope)")
    if tier not in SPLITS[split]:
        raise ValueError(f"unknown tier {tier!r}; choose from {list(SPLITS[split])}")
    return SPLITS[split][tier]


def can_be_drawn(case: Case, tier: str) -> bool:
    """Whether training on ``tier`` (its envelope) can produce ``case``: its operating point is a
    draw of the envelope and its plate, hardware and turbulence are the tier's own."""
    cells = set(envelope_cells(TIERS[tier].training_arguments()))
    ordinary = case.plate == Plate() and case.hardware.nominal and case.turbulence is None
    return ordinary and (case.reduced_speed, case.height) in cells
