"""Models trained for the slow tests (on the built-in data, four on the recorded poses), shared between test modules.

A test asks for models with ``@pytest.mark.trained("name", ...)`` and the ``trained_models`` fixture
(conftest.py); the session trains every model that the selected tests need once, two processes at a
time (one core each, longest first), and caches the files in the system's temp folder under a key that
hashes the package's model-side sources, the torch version and the model's recipe, so that a later
session reuses them unless the training code changed (set GPHDM_TEST_RETRAIN=1 to force).
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import torch

import gphdm

SRC = pathlib.Path(gphdm.__file__).resolve().parent
JOINTS = 24  # of the built-in data
# Every test model is trained with the shipped fit on subsets of the built-in data (four: of the second
# generator's motions to the recorded poses) that CI affords on 2 cores,
# no budget of the suite's own: Table I's models and the generation claims' model to the stopping rule (under a
# cap that the rule reaches first), the generation mechanics' models at fit()'s default cap; each model's record
# says whether it converged.


# eight grasps spread over the taxonomy (La, ET, PE, St, LD, MW, PS, Ri) and their reversed motions, in
# hand_grasps(per_grasp=1, reverse=True)'s order (the 19 forward motions, then the 19 reversed ones)
CLAIM_MOTIONS = [0, 1, 3, 5, 9, 10, 14, 18, 19, 20, 22, 24, 28, 29, 33, 37]
#: The cap of the models fitted to the stopping rule: above where each reaches it (the claims model at 7,596,
#: Table I's at 478-7,173, measured 2026-12-24), not a budget; a machine that ends elsewhere still stops, and
#: the model's record then says so.
RULE_CAP = 12000


# Table I at the shipped defaults on what CI affords (tests/test_fidelity.py): the eight grasps' forward motions
TABLE_MOTIONS = CLAIM_MOTIONS[:8]

# the generation and explorer tests' models: the grasps of their far pairs (tests/test_generation.py FAR_PAIRS:
# La-St, Ri-PS, ET-LD, PE-MW, Qu-TP), one forward motion each in hand_grasps(per_grasp=1)'s order, and with
# reverse=True their reversed motions (19 later)
GENERATION_MOTIONS = [0, 1, 2, 3, 5, 9, 10, 14, 17, 18]
GENERATION_MOTIONS_REVERSED = GENERATION_MOTIONS + [i + 19 for i in GENERATION_MOTIONS]


def _recipe(latent_dim: int, geometry: str, dynamics: bool, **data) -> dict:
    """fit()'s default cap (a recipe's ``iterations`` may set another) and the same seed for every model; the
    dynamics prior weighted by Dy/D ('balanced', as the CLI's demo and compare), the latent prior of the
    models without dynamics by 1; ``data``: keyword arguments of gphdm.datasets.hand_grasps (default: the
    built-in dataset itself), or of preshaped_from_grasp_poses with the recipe's ``source="preshaped"``."""
    return {"latent_dim": latent_dim, "geometry": geometry, "dynamics": dynamics,
            "dynamics_weight": JOINTS / latent_dim if dynamics else 1.0,
            "iterations": None, "seed": 0, "data": data, "back_constraints": False}


RECIPES = {
    # the generation mechanics and the explorer: the far pairs' ten grasps, one motion each
    "gphdm-2d": dict(_recipe(2, "hyperbolic", True, per_grasp=1), subset=GENERATION_MOTIONS),
    "gphdm-3d": dict(_recipe(3, "hyperbolic", True, per_grasp=1), subset=GENERATION_MOTIONS),
    # with the reversed motions (grasp back to rest), as the paper's Sec. V-B
    "gphdm-2d-reversed": dict(_recipe(2, "hyperbolic", True, per_grasp=1, reverse=True), subset=GENERATION_MOTIONS_REVERSED),
    "gphdm-3d-reversed": dict(_recipe(3, "hyperbolic", True, per_grasp=1, reverse=True), subset=GENERATION_MOTIONS_REVERSED),
    # the generation claims (tests/test_generation_claims.py), on what CI affords (eight grasps, one motion each
    # and its reverse), fitted to the training stopping rule: at fit()'s default cap (1,000 iterations) it was
    # a fit in mid-creep (163.165) whose claims moved with the machine's rounding; the rule is reached at
    # iteration 7,596 (170.042; 364-388 s on one core of the 2026-12-24 VM), under a cap of 12,000 so that a
    # machine that ends elsewhere still stops (its record then says so, and the claims tests print it)
    "gphdm-2d-reversed-converged": dict(_recipe(2, "hyperbolic", True, per_grasp=1, reverse=True), subset=CLAIM_MOTIONS,
                                        dynamics_weight="balanced", iterations=RULE_CAP),
}
# the mean-prediction claim (tests/test_generation.py): the free 2-D GPHDM of Table I below
# ("table-gphdm-2d-free") and its 3-D twin, fitted to the stopping rule on the eight grasps
RECIPES["gphdm-3d-claims"] = dict(_recipe(3, "hyperbolic", True, per_grasp=1), subset=TABLE_MOTIONS,
                                  dynamics_weight="balanced", iterations=RULE_CAP)
# Table I by the paper's protocol (back-constrained), with the taxonomy-based back-constraints and with free
# latents, every model to the stopping rule with the default weights (the 'balanced' dynamics weight), as
# `gphdm compare --iterations 12000` trains them (at fit()'s default cap of 1,000, 9 of these 12 fits
# stopped at the cap: measured 2026-12-24, the rule reached at 478-7,173 iterations)
#: the paper's four models: (name, geometry, dynamics)
_PAPER_MODELS = (("gplvm", "euclidean", False), ("gpdm", "euclidean", True),
                 ("gphlvm", "hyperbolic", False), ("gphdm", "hyperbolic", True))
for _name, _geometry, _dynamics in _PAPER_MODELS:
    for _protocol, _bc in (("bc", True), ("free", False), ("tax", True)):
        RECIPES[f"table-{_name}-2d-{_protocol}"] = dict(
            _recipe(2, _geometry, _dynamics, per_grasp=1), subset=TABLE_MOTIONS,
            dynamics_weight="balanced", back_constraints=_bc, iterations=RULE_CAP,
            **({"back_constraint_kernel": "taxonomy"} if _protocol == "tax" else {}))
# Table I on motions the models were not designed on: the second generator's preshaped reaches to the
# recorded poses (gphdm.datasets.preshaped_from_grasp_poses, one per grasp), the same eight grasps, the
# taxonomy-based back-constraints (the default protocol), to the stopping rule; they need the recorded poses
# beside the checkout (``ensure(..., poses=...)``)
TABLE_GRASPS = ["La", "ET", "PE", "St", "LD", "MW", "PS", "Ri"]
for _name, _geometry, _dynamics in _PAPER_MODELS:
    RECIPES[f"table-{_name}-2d-tax-preshaped"] = dict(
        _recipe(2, _geometry, _dynamics, per_grasp=1), source="preshaped", grasps=TABLE_GRASPS,
        dynamics_weight="balanced", back_constraints=True, back_constraint_kernel="taxonomy", iterations=RULE_CAP)


def needs_poses(name: str) -> bool:
    """Whether the model ``name`` is trained on the recorded poses (which a user's clone may not have)."""
    return RECIPES[name].get("source") == "preshaped"


# single-core seconds of each fit (its record's, 2026-12-24 VM), only to start the longest fits first
_SECONDS = {"gphdm-2d-reversed-converged": 364, "table-gphdm-2d-bc": 122, "gphdm-3d-reversed": 96,
            "gphdm-2d-reversed": 88, "table-gphlvm-2d-free": 36, "table-gphlvm-2d-tax": 21, "table-gpdm-2d-bc": 20,
            "table-gphlvm-2d-bc": 19, "table-gpdm-2d-free": 19, "gphdm-2d": 17, "table-gplvm-2d-free": 15,
            "table-gplvm-2d-tax": 15, "gphdm-3d": 13, "gphdm-3d-claims": 9, "table-gphdm-2d-tax": 8,
            "table-gplvm-2d-bc": 8, "table-gphdm-2d-free": 7, "table-gpdm-2d-tax": 4,
            "table-gphlvm-2d-tax-preshaped": 34, "table-gphdm-2d-tax-preshaped": 14,
            "table-gplvm-2d-tax-preshaped": 11, "table-gpdm-2d-tax-preshaped": 6}

_TRAIN = """
import json, sys, torch, gphdm, gphdm.datasets
torch.set_num_threads(1)
r = json.loads(sys.argv[1])
m = gphdm.GPHDM(r["latent_dim"], geometry=r["geometry"], dynamics=r["dynamics"], dynamics_weight=r["dynamics_weight"],
                back_constraints=r["back_constraints"], back_constraint_kernel=r.get("back_constraint_kernel", "data"))
if r.get("source") == "preshaped":  # the recorded poses' files: sys.argv[3:5]
    data = gphdm.datasets.preshaped_from_grasp_poses(sys.argv[3], sys.argv[4], **r["data"])
else:
    data = gphdm.datasets.hand_grasps(**r["data"])
if r.get("subset") is not None:
    data = data.subset(r["subset"])
if r.get("grasps") is not None:
    data = data.subset([i for i, e in enumerate(data.end_nodes) if e in r["grasps"]])
kw = {} if r["iterations"] is None else {"iterations": r["iterations"]}  # None: fit()'s default cap
m.fit(data, seed=r["seed"], progress=False, **kw)
m.save(sys.argv[2])
"""


def cache_key(recipe: dict, files=()) -> str:
    """The model-side sources, the torch version, the recipe and the contents of the data ``files`` it reads."""
    h = hashlib.sha256()
    for f in files:
        h.update(pathlib.Path(f).read_bytes())
    for f in sorted(SRC.rglob("*.py")):
        rel = f.relative_to(SRC).as_posix()
        if rel.startswith(("generation/", "plotting/", "explorer/", "cli/", "metrics/")):
            continue  # not used by training
        h.update(rel.encode())
        h.update(f.read_bytes())
    h.update(f"{torch.__version__} {json.dumps(recipe, sort_keys=True)}".encode())
    return h.hexdigest()[:16]


def ensure(names, workers: int = 2, poses=None) -> dict:
    """{name: path} of the trained models, training the missing ones (``workers`` processes at once);
    ``poses``: (npz, csv) of the recorded poses, for the models that need them (:func:`needs_poses`)."""
    unknown = sorted(set(names) - set(RECIPES))
    if unknown:
        raise KeyError(f"no recipe for the test model(s) {unknown}; known: {sorted(RECIPES)}")
    if poses is None and any(needs_poses(n) for n in names):
        raise ValueError(f"the test models {[n for n in names if needs_poses(n)]} need the recorded poses")
    folder = pathlib.Path(tempfile.gettempdir()) / "gphdm-test-cache"
    folder.mkdir(exist_ok=True)
    paths = {n: folder / f"{n}-{cache_key(RECIPES[n], poses if needs_poses(n) else ())}.pt" for n in names}
    retrain = os.environ.get("GPHDM_TEST_RETRAIN") == "1"
    todo = sorted((n for n, p in paths.items() if retrain or not _loads(p)),
                  key=lambda n: -_SECONDS.get(n, 0))
    running: dict = {}
    failures = []
    while todo or running:
        while todo and len(running) < workers:
            n = todo.pop(0)
            tmp = paths[n].with_suffix(".part")
            log = tempfile.TemporaryFile()  # not a pipe: a chatty process must not block on a full one
            extra = [str(f) for f in poses] if needs_poses(n) else []
            running[n] = (subprocess.Popen([sys.executable, "-c", _TRAIN, json.dumps(RECIPES[n]), str(tmp), *extra],
                                           stdout=log, stderr=subprocess.STDOUT), tmp, log)
        for n, (p, tmp, log) in list(running.items()):
            if p.poll() is None:
                continue
            log.seek(0)
            out = log.read().decode(errors="replace")
            log.close()
            del running[n]
            if p.returncode != 0:
                failures.append(f"training the test model {n} failed:\n{out[-3000:]}")
            else:
                os.replace(tmp, paths[n])
                for old in folder.glob(f"{n}-*.pt"):  # files of older sources are of no further use
                    key = old.stem[len(n) + 1:]
                    if old != paths[n] and len(key) == 16 and all(c in "0123456789abcdef" for c in key):
                        old.unlink(missing_ok=True)
        time.sleep(0.2)
    if failures:
        raise RuntimeError("\n".join(failures))
    return paths


def _loads(path: pathlib.Path) -> bool:
    if not path.exists():
        return False
    try:
        gphdm.load(path)
        return True
    except gphdm.GPHDMError:  # a broken cache file: train again
        return False
