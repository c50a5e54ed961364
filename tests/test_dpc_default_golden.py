"""The default `dpc` stays as shipped: its weights files and its decisions.

Recorded from the shipped agent before the variants were added (branch `dpcvar`, on top of
commit 7c5671c): the classifier output (float32) and the actions on a seeded set of synthetic
observations over all 18 archetypes, and the actions of a one-hour real episode in both
layouts. The weights files and the actions (integers) are compared exactly; the classifier
outputs within ``tests/_golden.RTOL_FLOAT32`` against ``tests/data/dpc_default_golden.json``
(``python tests/test_dpc_default_golden.py`` writes it, and only where it reproduces the
recorded digests bit for bit).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from _golden import ATOL_FLOAT32, RTOL_FLOAT32
from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent
from gridhvac_env.agents.dpc.store import shipped_weights_dir

H = HORIZON_STEPS
SHIPPED_NPZ_SHA256 = "b906e61efbfe8d7fb147ef963fd2b2564dfa6356ab660bd2532761a2deb646e0"
"""sha256 of the `sha256sum archetype_*.npz` listing of the shipped folder (sorted names)."""
SYNTHETIC_MODE_SHA256 = "b12de172836a51947b59f2b88288d499f4ba9872f0bd9e6546202647d6bd0b78"
SYNTHETIC_ACTION_SHA256 = "f28daa5400f0e3887fe3e846a70c9de7ba48e3c9211aaa4d3bf87686f33f0ae7"
EPISODE_SHA256 = {  # layout -> (actions, classifier outputs), day 07-15, 10:00-11:00, reset seed 0
    "paper": ("30fcb91eea9234571fb4cf2ccda53b3f93baea4ae061b7270e348ff30275d818",
              "1b43a6a7da1d445d4abddd9c0f0b41dfafcd901dfde7b819ce986dd8f37dac8b"),
    "individual": ("a90e8c309f88ca60738e8d76752fb67ae3c89c202edde20589fa1e55a87b6f7b",
                   "09708d28517484996827d6f0fea08e74e657e2a73c4eddbe31ce84e4785d0f44"),
}


MODE_FIXTURE = Path(__file__).parent / "data" / "dpc_default_golden.json"


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def synthetic_case() -> tuple[list[HomeInfo], np.ndarray]:
    """360 homes (20 per archetype) and one seeded observation each."""
    rng = np.random.default_rng(2024)
    n = 18 * 20
    arch = np.tile(np.arange(18), 20)
    homes = [HomeInfo(agent=f"h{i:03d}", load="S890", bus="890", archetype=int(a), weight=1.0)
             for i, a in enumerate(arch)]
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    sp = rng.uniform(22, 27, n)
    ob.build_observations(
        obs, t_in_c=sp + rng.normal(0, 1.5, n), comfort_low_c=np.repeat((sp - 1)[:, None], H, 1),
        comfort_high_c=np.repeat((sp + 1)[:, None], H, 1), t_out_c=rng.uniform(15, 35, (n, H)),
        pv_fraction=rng.uniform(0, 1, (n, H)), pv_signal=(rng.uniform(0, 1, (n, H)) > 0.5).astype(float),
        minute=600, ac_on=rng.integers(0, 2, n), locked=np.zeros(n), v_bus_pu=np.ones(n))
    return homes, obs


def test_shipped_default_weights_files_are_unchanged():
    names = sorted(p.name for p in shipped_weights_dir().glob("archetype_*.npz"))
    assert len(names) == 18
    listing = "".join(f"{hashlib.sha256((shipped_weights_dir() / n).read_bytes()).hexdigest()}  "
                      f"agents/dpc/weights/{n}\n" for n in names)
    assert hashlib.sha256(listing.encode()).hexdigest() == SHIPPED_NPZ_SHA256, listing


def episode(layout: str) -> tuple[np.ndarray, np.ndarray]:
    """(actions (60, n) int64, classifier outputs (60, n) float32) of the recorded hour."""
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.scenarios import ENV_VARIANTS

    env_id = next(v.env_id for v in ENV_VARIANTS if v.scenario == "nosync" and v.layout == layout)
    env = gym.make(env_id, day="07-15", start_minute=600, episode_minutes=60)
    agent = DPCAgent(env.unwrapped.agent_metadata())
    obs, _ = env.reset(seed=0)
    actions, modes = [], []
    truncated = False
    while not truncated:
        a = agent.act_array(obs)
        actions.append(a.astype(np.int64))
        modes.append(agent.mode(obs).astype(np.float32))
        obs, _, _, truncated, _ = env.step(a)
    env.close()
    return np.asarray(actions), np.asarray(modes)


def _episode_sha(actions: np.ndarray, modes: np.ndarray) -> tuple[str, str]:
    ha, hm = hashlib.sha256(), hashlib.sha256()
    for a, m in zip(actions, modes):
        ha.update(a.tobytes())
        hm.update(m.tobytes())
    return ha.hexdigest(), hm.hexdigest()


def _close(got: np.ndarray, want, what: str) -> None:
    np.testing.assert_allclose(np.asarray(got, np.float64), np.asarray(want, np.float64),
                               rtol=RTOL_FLOAT32, atol=ATOL_FLOAT32, err_msg=what)


def test_default_dpc_decides_as_recorded_on_synthetic_observations():
    homes, obs = synthetic_case()
    agent = DPCAgent(homes)
    _close(agent.mode(obs), STORED["synthetic_mode"], "classifier output")
    assert _sha(agent.act_array(obs)) == SYNTHETIC_ACTION_SHA256


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_default_dpc_takes_the_recorded_actions_in_a_real_hour(layout):
    actions, modes = episode(layout)
    assert _episode_sha(actions, modes)[0] == EPISODE_SHA256[layout][0]
    _close(modes.astype(np.float64).sum(axis=1), STORED["episode_mode_sum_per_minute"][layout], f"{layout} classifier outputs")


def write() -> None:
    """Write the classifier outputs' fixture, refusing unless they give the recorded digests."""
    homes, obs = synthetic_case()
    mode = DPCAgent(homes).mode(obs)
    assert _sha(mode) == SYNTHETIC_MODE_SHA256, "this environment does not reproduce the recorded outputs"
    out = {"synthetic_mode": mode.astype(np.float64).tolist(), "episode_mode_sum_per_minute": {}}
    for layout in EPISODE_SHA256:
        actions, modes = episode(layout)
        assert _episode_sha(actions, modes) == EPISODE_SHA256[layout], layout
        out["episode_mode_sum_per_minute"][layout] = modes.astype(np.float64).sum(axis=1).tolist()
    MODE_FIXTURE.write_text(json.dumps(out, indent=0) + "\n", encoding="utf-8")
    print(f"wrote {MODE_FIXTURE}")


STORED = json.loads(MODE_FIXTURE.read_text(encoding="utf-8")) if MODE_FIXTURE.exists() else {}

if __name__ == "__main__":
    write()
    sys.exit(0)
