"""A generated motion: the latent path, its decoded joint trajectory and predictive variance (docs/math.md Sec. 5).

Files (written atomically: a temporary file in the target's folder, then :func:`os.replace`):

- ``.csv``: a header ``step, time, <joint names...>, variance, x0, x1, ...`` then one row per path point
  (``time`` where the motion has a time axis; files written before it have none);
  the labels (method, start, goal, energy) are kept in ``#`` comment lines before the header.
- ``.npz``: plain arrays only (no pickles): ``latent`` [M, A], ``mean`` [M, Dy], ``var`` [M],
  ``joint_names`` [Dy] (unicode), ``method``, ``start``, ``goal`` (0-d unicode), ``energy``
  (0-d float64, NaN when unknown), ``info`` (JSON), and ``time`` [M] and ``latent_raw`` [M, A] where present.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from gphdm._files import atomic_write_bytes
from gphdm.errors import GPHDMError

__all__ = ["Motion", "SUFFIXES"]

SUFFIXES = (".csv", ".npz")


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise GPHDMError(
            f"{path}: unsupported motion file suffix {path.suffix or '(none)'!r}; use one of {', '.join(SUFFIXES)}"
        )
    return suffix


def _as_tensor(values, name: str, ndim: int) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(values, dtype=np.float64) if not torch.is_tensor(values) else values)
    t = t.detach().to(dtype=torch.float64, device="cpu")
    if t.dim() != ndim:
        raise GPHDMError(f"Motion.{name} must have {ndim} dimension(s), got shape {tuple(t.shape)}")
    return t


@dataclass
class Motion:
    """A generated latent path and its decoding.

    Attributes
    ----------
    latent : [M, A] latent points (A = D + 1 hyperbolic, D Euclidean)
    mean : [M, Dy] decoded joint angles (GP posterior mean, data mean added back)
    var : [M] GP predictive variance at each latent point
    joint_names : the Dy column names
    method : the generation method ("mean", "conditional", "pullback", "geodesic")
    start, goal : labels of the end points (a class name, "point", or "" for none)
    energy : the curve energy under the expected pullback metric of the method's own path (``latent_raw``),
        when computed (else None)
    time : [M] or None, each point's time in frames of the training data (:mod:`gphdm.generation.timing`;
        ``info["timing"]`` says how it was assigned)
    latent_raw : [M, A] or None, the method's path before retiming (None when it was not retimed)
    """

    latent: torch.Tensor
    mean: torch.Tensor
    var: torch.Tensor
    joint_names: list = field(default_factory=list)
    method: str = ""
    start: str = ""
    goal: str = ""
    energy: float | None = None
    info: dict = field(default_factory=dict)
    time: torch.Tensor | None = None
    latent_raw: torch.Tensor | None = None

    def __post_init__(self):
        self.latent = _as_tensor(self.latent, "latent", 2)
        self.mean = _as_tensor(self.mean, "mean", 2)
        self.var = _as_tensor(self.var, "var", 1)
        self.joint_names = [str(n) for n in self.joint_names]
        M = self.latent.shape[0]
        if self.mean.shape[0] != M or self.var.shape[0] != M:
            raise GPHDMError(f"Motion: latent ({M} points), mean ({self.mean.shape[0]}) and var "
                             f"({self.var.shape[0]}) must have the same number of rows")
        if self.joint_names and len(self.joint_names) != self.mean.shape[1]:
            raise GPHDMError(f"Motion: {len(self.joint_names)} joint names for {self.mean.shape[1]} mean columns")
        if not self.joint_names:
            self.joint_names = [f"y{j}" for j in range(self.mean.shape[1])]
        self.method, self.start = str(self.method), str(self.start)
        self.goal = "" if self.goal is None else str(self.goal)
        if self.energy is not None:
            self.energy = float(self.energy)
        self.info = dict(self.info or {})
        if self.time is not None:
            self.time = _as_tensor(self.time, "time", 1)
            if self.time.shape[0] != M:
                raise GPHDMError(f"Motion: time has {self.time.shape[0]} entries for {M} points")
        if self.latent_raw is not None:
            self.latent_raw = _as_tensor(self.latent_raw, "latent_raw", 2)

    @property
    def stopped_early(self) -> bool:
        """True when the method's optimizer did not converge or returned its starting path."""
        return bool(self.info) and (self.info.get("converged") is False or bool(self.info.get("returned_start")))

    def info_line(self) -> str:
        """How the motion was made, in one line (written in the CSV header)."""
        i = self.info
        if not i:
            return ""
        parts = [f"iterations={i.get('iterations')}", f"converged={i.get('converged')}"]
        if i.get("returned_start"):
            parts.append("returned its starting path")
        if i.get("stop_reason"):
            parts.append(f"stop={i['stop_reason']}")
        return "; ".join(parts)

    def __len__(self) -> int:
        return int(self.latent.shape[0])

    @property
    def steps(self) -> int:
        return len(self)

    def __repr__(self) -> str:
        goal = f" -> {self.goal}" if self.goal else ""
        return f"<Motion {self.method} {self.start}{goal}: {len(self)} points, {self.mean.shape[1]} joints>"

    # -- files ------------------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write to ``path``: ``.csv`` or ``.npz`` by suffix (anything else is a :class:`GPHDMError`)."""
        path = Path(path)
        return self.to_csv(path) if _suffix(path) == ".csv" else self.to_npz(path)

    def to_csv(self, path) -> Path:
        path = Path(path)
        buf = io.StringIO()
        energy = "" if self.energy is None else repr(self.energy)
        buf.write(f"# gphdm motion: method={self.method}; start={self.start}; goal={self.goal}; energy={energy}\n")
        if self.info:
            buf.write(f"# info: {json.dumps(self.info, sort_keys=True)}\n")
        w = csv.writer(buf, lineterminator="\n")
        A = self.latent.shape[1]
        timed = self.time is not None
        w.writerow(["step", *(["time"] if timed else []), *self.joint_names, "variance", *[f"x{i}" for i in range(A)]])
        lat, mean, var = self.latent.numpy(), self.mean.numpy(), self.var.numpy()
        for i in range(len(self)):
            t = [repr(float(self.time[i]))] if timed else []
            w.writerow([i, *t, *map(repr, mean[i].tolist()), repr(float(var[i])), *map(repr, lat[i].tolist())])
        atomic_write_bytes(path, buf.getvalue().encode("utf-8"))
        return path

    def to_npz(self, path) -> Path:
        path = Path(path)
        buf = io.BytesIO()
        np.savez(buf, latent=self.latent.numpy(), mean=self.mean.numpy(), var=self.var.numpy(),
                 joint_names=np.asarray(self.joint_names, dtype=np.str_), method=np.asarray(self.method, dtype=np.str_),
                 start=np.asarray(self.start, dtype=np.str_), goal=np.asarray(self.goal, dtype=np.str_),
                 energy=np.asarray(math.nan if self.energy is None else self.energy, dtype=np.float64),
                 info=np.asarray(json.dumps(self.info, sort_keys=True), dtype=np.str_),
                 **({} if self.time is None else {"time": self.time.numpy()}),
                 **({} if self.latent_raw is None else {"latent_raw": self.latent_raw.numpy()}))
        atomic_write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path) -> "Motion":
        """Read a motion written by :meth:`save` (``.csv`` or ``.npz``)."""
        path = Path(path)
        suffix = _suffix(path)
        if not path.is_file():
            raise GPHDMError(f"{path}: no such motion file")
        return cls._load_csv(path) if suffix == ".csv" else cls._load_npz(path)

    @classmethod
    def _load_npz(cls, path: Path) -> "Motion":
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:  # zipfile / format errors
            raise GPHDMError(f"{path}: not a readable .npz motion file ({exc})") from None
        missing = [k for k in ("latent", "mean", "var") if k not in data]
        if missing:
            raise GPHDMError(f"{path}: missing key(s) {', '.join(missing)}")
        text = lambda k: str(data[k][()]) if k in data else ""  # noqa: E731
        energy = float(data["energy"][()]) if "energy" in data else math.nan
        names = [str(n) for n in data["joint_names"].tolist()] if "joint_names" in data else []
        try:
            info = json.loads(text("info")) if text("info") else {}
            return cls(latent=data["latent"], mean=data["mean"], var=data["var"], joint_names=names,
                       method=text("method"), start=text("start"), goal=text("goal"),
                       energy=None if math.isnan(energy) else energy, info=info, time=data.get("time"),
                       latent_raw=data.get("latent_raw"))
        except (TypeError, ValueError) as exc:  # JSONDecodeError is a ValueError
            raise GPHDMError(f"{path}: {exc}") from None

    @classmethod
    def _load_csv(cls, path: Path) -> "Motion":
        labels = {}
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            raise GPHDMError(f"{path}: not a UTF-8 text file") from None
        body = []
        info = {}
        for line in lines:
            if line.startswith("# info:") and not body:
                try:
                    info = json.loads(line[len("# info:"):])
                except ValueError:
                    raise GPHDMError(f"{path}: the '# info:' header line is not valid JSON") from None
            elif line.startswith("#") and not body:
                text = line[1:].split(":", 1)[-1]
                for part in text.split(";"):
                    if "=" in part:
                        k, v = part.split("=", 1)
                        labels[k.strip()] = v.strip()
            elif line.strip():
                body.append(line)
        rows = list(csv.reader(body))
        if not rows:
            raise GPHDMError(f"{path}: empty motion file (no header)")
        header = rows[0]
        if not header or header[0] != "step" or "variance" not in header:
            raise GPHDMError(f"{path}: row 1 must be the header 'step, <joints...>, variance, x0, ...', got {header[:3]}")
        iv = header.index("variance")
        first = 2 if len(header) > 1 and header[1] == "time" else 1  # files before the time axis have none
        joints, latent_cols = header[first:iv], header[iv + 1:]
        if not latent_cols:
            raise GPHDMError(f"{path}: no latent columns (x0, x1, ...) after 'variance'")
        values = []
        for r, row in enumerate(rows[1:], start=2):
            if len(row) != len(header):
                raise GPHDMError(f"{path}: data row {r} has {len(row)} fields, the header has {len(header)}")
            try:
                values.append([float(v) for v in row])
            except ValueError:
                raise GPHDMError(f"{path}: data row {r} has a non-numeric field") from None
        if not values:
            raise GPHDMError(f"{path}: no data rows")
        arr = np.asarray(values, dtype=np.float64)
        energy = labels.get("energy", "")
        return cls(latent=arr[:, iv + 1:], mean=arr[:, first:iv], var=arr[:, iv], joint_names=joints,
                   method=labels.get("method", ""), start=labels.get("start", ""), goal=labels.get("goal", ""),
                   energy=float(energy) if energy else None, info=info, time=arr[:, 1] if first == 2 else None)
