"""Model files of older formats, written from a current one (for the tests that they still load)."""

import json


def as_format_3(payload: dict) -> dict:
    """A saved model's (or checkpoint's) payload written back in format 3: the noises as raw_noise_y /
    raw_noise_x, their floors and the prior locations in the metadata's prior_locs, no kernel name in the
    configuration, the training record under its former key names (how files of that format hold them)."""
    meta = json.loads(payload["meta"])
    state, locs = dict(payload["state"]), {}
    for name, key, kernel in (("likelihood_noise", "y", "kernel_y"), ("dynamics_noise", "x", "kernel_x")):
        if f"{name}.raw" not in state:
            continue
        state[f"raw_noise_{key}"] = state.pop(f"{name}.raw")
        locs[f"noise_floor_{key}"] = float(state.pop(f"{name}.floor"))
        locs[f"noise_{key}"] = float(state.pop(f"{name}.prior_loc"))
        locs[f"outputscale_{key}"] = float(state.pop(f"{kernel}.outputscale_prior_loc"))
        state.pop(f"{kernel}.outputscale_prior_scale")
    meta["prior_locs"] = locs
    meta["config"].pop("kernel", None)  # format 3 had one kernel per geometry, unnamed
    for old, new in (("rollbacks", "restarts"), ("lr_cuts", "nonfinite_trials")):  # the record's former names
        for record in (meta.get("fit_info"), payload.get("fit_record")):
            if record and new in record:
                record[old] = record.pop(new)
    return dict(payload, version=3, meta=json.dumps(meta), state=state)
