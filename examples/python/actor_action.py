"""The deterministic action of a una run's actor, read from the
`actor.safetensors` of its checkpoint with numpy alone (no torch, no una):

    python actor_action.py RUN_FOLDER OBSERVATION_JSON [HUMAN_ACTION_JSON]

prints the action as a JSON list. It is the action `una eval`'s ai-only row
takes: the actor's AI alone, for every method (hil-sac and rpl-sac also read
the human's action, given as the third argument; zeros when left out).
Needs `pip install numpy safetensors`.
"""

import json
import sys
from pathlib import Path

import numpy as np
from safetensors import safe_open


def load(path):
    """The actor's tensors and metadata; `path` is a run folder, a
    checkpoint folder or the file itself."""
    path = Path(path)
    for candidate in (path, path / "actor.safetensors", path / "checkpoint" / "actor.safetensors"):
        if candidate.is_file():
            try:
                with safe_open(str(candidate), framework="numpy") as f:
                    weights, meta = {k: f.get_tensor(k) for k in f.keys()}, f.metadata() or {}
            except Exception as e:
                raise SystemExit(f"{candidate}: not a safetensors file ({e})")
            if meta.get("format") != "una-actor":
                raise SystemExit(f"{candidate}: not a una actor (give the run folder, or its checkpoint's actor.safetensors)")
            return weights, meta
    raise SystemExit(f"{path}: no actor.safetensors (is this a run folder?)")


def action(weights, meta, observation, human=None):
    """The actor's deterministic action: tanh of the mean of its heaviest
    component, as the file's `action` metadata says."""
    act_dim, k, obs_dim = int(meta["act_dim"]), int(meta["components"]), int(meta["obs_dim"])
    state = np.asarray(observation, dtype=np.float32)
    if state.shape != (obs_dim,) or not np.all(np.isfinite(state)):
        raise SystemExit(f"the observation must be {obs_dim} finite numbers (this actor's obs_dim), not {observation!r}")
    reads_human = meta["state"] != "the observation"
    if human is not None and not reads_human:
        raise SystemExit(f"{meta['method']}'s actor does not read the human's action: leave it out")
    if reads_human:
        h = np.zeros(act_dim, dtype=np.float32) if human is None else np.asarray(human, dtype=np.float32)
        if h.shape != (act_dim,) or not np.all(np.isfinite(h)):
            raise SystemExit(f"the human's action must be {act_dim} finite numbers, not {human!r}")
        state = np.concatenate([state, h])

    def layer(name, x):
        return x @ weights[name + ".weight"] + weights[name + ".bias"]

    hidden = np.maximum(layer("trunk.l2", np.maximum(layer("trunk.l1", state), 0)), 0)
    means = layer("mean", hidden).reshape(k, act_dim)
    best = int(np.argmax(layer("logits", hidden))) if k > 1 else 0
    return np.tanh(means[best])


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        raise SystemExit(__doc__)
    weights, meta = load(sys.argv[1])
    human = json.loads(sys.argv[3]) if len(sys.argv) == 4 else None
    print(json.dumps([float(x) for x in action(weights, meta, json.loads(sys.argv[2]), human)]))
