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
            with safe_open(str(candidate), framework="numpy") as f:
                return {k: f.get_tensor(k) for k in f.keys()}, f.metadata()
    raise SystemExit(f"{path}: no actor.safetensors (is this a run folder?)")


def action(weights, meta, observation, human=None):
    """The actor's deterministic action: tanh of the mean of its heaviest
    component, as the file's `action` metadata says."""
    act_dim, k = int(meta["act_dim"]), int(meta["components"])
    state = np.asarray(observation, dtype=np.float32)
    if meta["state"] != "the observation":
        h = np.zeros(act_dim, dtype=np.float32) if human is None else np.asarray(human, dtype=np.float32)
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
