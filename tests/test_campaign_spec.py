"""Campaign specs: a bad key is refused by name; each flight is a pure function of (spec,
index), whatever chunk flies it, and flies as the in-process experiment backend does."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from offboard.errors import ConfigError
from sim.campaign.flights import References, campaign_flight
from sim.campaign.runner import ControllerPool, fly_chunk
from sim.campaign.spec import spec_from_mapping
from sim.experiments.backend import InProcessBackend
from sim.experiments.flights import FlightSpec
from sim.experiments.metrics import flight_metrics
from sim.plant import ParamScales


def _raw(**changes: Any) -> dict[str, Any]:
    raw: dict[str, Any] = {
        "name": "t",
        "seed": 5,
        "samples": 6,
        "duration_s": 2.0,
        "rms_after_s": 0.5,
        "references": [{"step": {"axis": "x", "size_m": 2.0}}, {"helix": {}}],
        "controllers": [
            {"name": "flight", "profile": "flight"},
            {"name": "pid", "controller": "pid"},
        ],
        "parameters": {
            "input_delay_s": {"uniform": [0.0, 0.03]},
            "motor_time_constant_s": {"grid": [0.0, 0.02]},
            "mass_scale": {"normal": [1.0, 0.1]},
            "wind_x_m_s": {"choice": [0.0, 3.0]},
            "gust_std_m_s": {"uniform": [0.0, 1.0]},
            "noise_scale": {"choice": [0.0, 1.0]},
            "roll_deg": {"uniform": [-5.0, 5.0]},
        },
    }
    raw.update(changes)
    return raw


@pytest.mark.parametrize(
    ("raw", "key"),
    [
        (_raw(sample=3), "sample"),
        (_raw(parameters={"mass_scael": 1.1}), "parameters.mass_scael"),
        (_raw(parameters={"mass_scale": {"gaussian": [1, 0.1]}}), "parameters.mass_scale.gaussian"),
        (_raw(parameters={"input_delay_s": {"uniform": [0.0, 2.0]}}), "parameters.input_delay_s"),
        (_raw(controllers=[{"name": "x", "profile": "fast"}]), "controllers[0].profile"),
        (_raw(controllers=[{"name": "x", "gain": 2}]), "controllers[0].gain"),
        (_raw(references=[{"step": {"axis": "w"}}]), "references[0].step.axis"),
        (_raw(samples=0), "samples"),
    ],
)
def test_a_bad_key_is_refused_by_name(raw: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        spec_from_mapping(raw, "spec.yaml")
    assert err.value.key == key
    assert f"key '{key}'" in str(err.value)
    assert "spec.yaml" in str(err.value)


def test_draws_depend_on_seed_and_sample_only() -> None:
    spec = spec_from_mapping(_raw())
    bigger = spec_from_mapping(_raw(samples=600))
    other_seed = spec_from_mapping(_raw(seed=6))
    for s in range(spec.samples):
        assert spec.sample_values(s) == bigger.sample_values(s)
    assert spec.sample_values(0) != other_seed.sample_values(0)
    # The grid parameter takes its values in turn.
    lags = [spec.sample_values(s)["motor_time_constant_s"] for s in range(4)]
    assert lags == [0.0, 0.02, 0.0, 0.02]
    assert spec.flights == 6 * 2 * 2


def test_a_flight_is_the_same_whatever_chunk_flies_it() -> None:
    spec = spec_from_mapping(_raw())
    pool = ControllerPool()
    first = fly_chunk(spec, list(range(0, 16)), pool).columns
    second = fly_chunk(spec, list(range(8, 24)), pool).columns  # reused controllers too
    fresh = fly_chunk(spec, list(range(8, 12)), ControllerPool()).columns
    for name, values in first.items():
        a = np.asarray(values[8:16], dtype=object)
        b = np.asarray(second[name][0:8], dtype=object)
        c = np.asarray(fresh[name], dtype=object)
        same = [
            x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
            for x, y in zip(a, b, strict=True)
        ]
        assert all(same), name
        same = [
            x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
            for x, y in zip(a[:4], c, strict=True)
        ]
        assert all(same), name


def test_a_campaign_flight_flies_as_the_in_process_backend() -> None:
    spec = spec_from_mapping(_raw())
    refs = References(spec)
    indices = [0, 1, 2, 5, 9]
    columns = fly_chunk(spec, indices, ControllerPool()).columns
    for row, index in enumerate(indices):
        f = campaign_flight(spec, index, refs)
        v = dict(f.values)
        scales = ParamScales(mass=v["mass_scale"])
        flight = FlightSpec(
            key=str(index), label="", config=f.config, initial_state=f.initial_state,
            reference=refs.references[f.reference_index], duration_s=spec.duration_s,
            scales=scales, plant_options=f.options, rms_after_s=spec.rms_after_s,
        )  # fmt: skip
        metrics = flight_metrics(InProcessBackend().fly(flight))
        assert columns["tracking_rms_m"][row] == pytest.approx(metrics.tracking_rms_m, abs=1e-9)
        assert columns["survived"][row] == (metrics.lost_at_s is None)
