"""The committed bound cache (results/bounds, written by ``python -m tune bound``): each document
is current (the main job reads it), its torque archive is the one it names, and each torque
sequence, replayed through the kernel (no CasADi here), reaches what the document says and is
below every controller the project has."""

from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

import wmr_gym
from tune.files import bound_cache
from wmr_gym import kernel
from wmr_gym.bounds import target_miss

CACHE = Path(__file__).resolve().parents[1] / "results" / "bounds"
DOCS = sorted(p for p in CACHE.glob("*Nm.json"))


def test_the_issue_s_scenarios_are_cached():
    names = {json.loads(p.read_text())["scenario"] for p in DOCS}
    assert {"paper-origin", "paper-offset", "circle"} <= names


@pytest.fixture(params=DOCS, ids=[p.stem for p in DOCS])
def cache(request):
    doc = json.loads(request.param.read_text())
    data = bound_cache.torques_path(request.param).read_bytes()
    return doc, data


def _replay(doc: dict, torques: np.ndarray):
    """The kernel's run of a cached ``t, tau_r, tau_l`` sequence, on its own step."""
    t = torques[:, 0]
    h = float(t[1] - t[0])
    assert np.allclose(np.diff(t), h, rtol=0, atol=1e-12)
    tr = wmr_gym.replay_torques(
        doc["scenario"], torques[:-1, 1:], torque_limit=doc["torque_limit"], dt=h
    )
    assert not tr.diverged
    assert tr.duration == pytest.approx(t[-1], abs=1e-9)
    return tr


def test_a_document_is_current_and_names_its_torque_archive(cache):
    doc, data = cache
    assert bound_cache.cached(doc["scenario"], doc["torque_limit"]) == doc
    assert hashlib.sha256(data).hexdigest() == doc["torques_sha256"]


def test_replayed_torques_reach_the_bounds_and_stay_within_the_limit(cache):
    doc, data = cache
    archive = np.load(io.BytesIO(data))
    for kind in bound_cache.KINDS:
        assert np.max(np.abs(archive[kind][:-1, 1:])) <= doc["torque_limit"]
    cost = _replay(doc, archive["minimum_cost"])
    assert cost.duration == pytest.approx(doc["window"])
    kernel_cost = float(
        wmr_gym.CostWeights().running(
            **{k: cost.metrics[k] for k in ("itae_position", "itae_heading", "energy")}
        )
    )
    assert kernel_cost == pytest.approx(doc["minimum_cost"], rel=1e-5)
    sc = wmr_gym.get_scenario(doc["scenario"])
    for kind, exact in (("minimum_time_band", False), ("minimum_time_exact", True)):
        tr = _replay(doc, archive[kind])
        assert tr.duration == pytest.approx(doc[kind], rel=1e-9)
        end = tr.data[-1, [getattr(kernel.COLUMN, c) for c in kernel.STATE_NAMES]]
        miss = target_miss(sc, end, tr.duration, exact)
        # the band's problem is tightened by BAND_MARGIN, so its replay lands inside the band
        assert miss <= (1e-6 if exact else 0.0), (kind, miss)


def test_the_bounds_are_below_every_controller(cache, every_controller):
    doc, _ = cache
    assert 0.0 < doc["minimum_time_band"] < doc["minimum_time_exact"]
    for label, controller, gains in every_controller:
        tr = wmr_gym.simulate(doc["scenario"], controller, gains, torque_limit=doc["torque_limit"])
        cost = float(wmr_gym.cost_from_metrics(tr.metrics))
        assert math.isfinite(doc["minimum_cost"]) and doc["minimum_cost"] <= cost, label
        settle = tr.metrics["settling_time_tracking"]
        assert doc["minimum_time_band"] <= settle, (label, settle)
