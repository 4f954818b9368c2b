"""The one parameter object of mc_ros, in SI units (REP 103), and its dimensionless form.

Names follow the paper (Ghosh, Ghosh & Chaudhuri, arXiv:2011.13767, Table 1 and Appendix A).
The scales of Appendix A are computed from the parameters, never hard-coded::

    l0  = sqrt(kBT / (omega_d0 * Gamma))     length   [m]
    tau = 1 / omega_d0                       time     [s]
    v0  = l0 / tau                           velocity [m/s]
    f   = kBT / l0 = sqrt(omega_d0 Gamma kBT) force   [N]

No ROS import here: the science must be usable from a notebook.

Length: a little over the house limit of ~400 lines since the formatting pass; the parameter
table, its validation and the preset lookup are one concept (what a parameter is and where
it comes from).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mc_ros.util.errors import McRosError

__all__ = [
    "Params",
    "Dimensionless",
    "ParameterError",
    "PARAM_SPECS",
    "ParamSpec",
    "NON_MODEL_KEYS",
    "parse_overrides",
    "read_params_file",
    "load_params",
    "preset_path",
    "list_presets",
]

#: One square micrometre [m^2], to express Table 1's Gamma = 893 kBT s/um^2.
_UM2 = 1.0e-12


class ParameterError(McRosError, ValueError):
    """A parameter value, name or file is invalid. The message names what is wrong."""


@dataclass(frozen=True)
class ParamSpec:
    """Description of one model parameter: SI unit, meaning and allowed range."""

    name: str
    unit: str
    description: str
    minimum: float = 0.0
    #: True when ``minimum`` itself is allowed (e.g. k_off = 0, v_u = 0).
    min_inclusive: bool = False
    maximum: float = math.inf
    #: True for counts (N_m, N_c): real in the mean-field analysis, integral in the kernel.
    count: bool = False
    #: True for a switch (``compliant_substrate``): a bool, ``true``/``false`` in overrides and
    #: YAML, a ROS BOOL parameter; the numeric fields above do not apply.
    boolean: bool = False

    def range_text(self) -> str:
        if self.boolean:
            return "true or false"
        lo = "[" if self.min_inclusive else "("
        hi = f"{self.maximum:g}]" if math.isfinite(self.maximum) else "inf)"
        return f"{lo}{self.minimum:g}, {hi}"

    def check(self, value: Any) -> float | bool:
        """Return ``value`` as float (a switch: as bool) or raise :class:`ParameterError`
        naming the parameter."""
        if self.boolean:
            if type(value).__name__ in ("bool", "bool_"):  # Python or numpy bool, nothing else
                return bool(value)
            raise ParameterError(
                f"{self.name}: expected true or false, got {type(value).__name__} {value!r}"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(
                f"{self.name}: expected a number in {self.unit}, "
                f"got {type(value).__name__} {value!r}"
            )
        x = float(value)
        ok = math.isfinite(x) and (x >= self.minimum if self.min_inclusive else x > self.minimum)
        ok = ok and x <= self.maximum
        if not ok:
            raise ParameterError(
                f"{self.name} = {value!r} is out of range: allowed {self.range_text()} {self.unit}"
            )
        return x


# a table, one parameter per entry as in the paper's Table 1: not reformatted
# fmt: off
_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("N_m", "1", "total number of myosin motors (0: clutches only)",
              min_inclusive=True, maximum=1e6, count=True),
    ParamSpec("N_c", "1", "total number of clutches", maximum=1e6, count=True),
    ParamSpec("v_u", "m/s", "unloaded motor velocity", min_inclusive=True, maximum=1.0),
    ParamSpec("v_b", "m/s", "back velocity magnitude; above stall motors move at -v_b",
              min_inclusive=True, maximum=1.0),
    ParamSpec("omega_a", "1/s", "motor attachment rate"),
    ParamSpec("omega_d0", "1/s", "bare motor detachment rate"),
    ParamSpec("k_on", "1/s", "clutch attachment rate"),
    ParamSpec("k_off", "1/s", "bare clutch detachment rate (0: permanently bound, Appendix D)",
              min_inclusive=True),
    ParamSpec("f_s", "N", "motor stall force"),
    ParamSpec("f_d", "N", "motor detachment force scale"),
    ParamSpec("F_b", "N", "clutch bond rupture force scale"),
    ParamSpec("kappa_m", "N/m", "motor spring constant"),
    ParamSpec("kappa_c", "N/m", "clutch spring constant"),
    ParamSpec("Gamma", "N s/m", "viscous friction coefficient of the actin bundle"),
    ParamSpec("kBT", "J", "thermal energy"),
    ParamSpec("sigma", "m", "motor step size (actin segment length)"),
    ParamSpec("k_s", "N/m", "substrate stiffness (assumed; the paper gives none)"),
    ParamSpec("compliant_substrate", "bool",
              "true: the clutches load a substrate spring k_s in series (Chan & Odde 2008; "
              "docs/substrate.md); false: a rigid substrate, k_s only converts traction to "
              "substrate_displacement (the paper)", boolean=True),
)
# fmt: on

#: Specs of every model parameter, by name, in the paper's order.
PARAM_SPECS: dict[str, ParamSpec] = {s.name: s for s in _SPECS}

#: Keys that may appear beside the model parameters in a ROS parameter file (node settings).
NON_MODEL_KEYS = frozenset(
    {
        "seed",
        "model",
        "publish_rate",
        "real_time_factor",
        "frame_id",
        "record",
        "record_dir",
        "use_sim_time",
        "force_velocity",
        "sample_period",
        "tick_rate",
    }
)


@dataclass(frozen=True)
class Dimensionless:
    """Appendix A's dimensionless parameters (tilde quantities) and the scales used."""

    N_m: float
    N_c: float
    omega: float  #: omega_a / omega_d0
    v_u: float
    v_b: float
    k_on: float
    k_off: float
    f_s: float
    f_d: float
    F_b: float
    kappa_m: float
    kappa_c: float
    sigma: float
    l0: float  #: length scale [m]
    tau: float  #: time scale [s]
    v0: float  #: velocity scale [m/s]
    f: float  #: force scale [N]
    k_s: float = math.inf  #: substrate stiffness k_s l0 / f (inf: rigid)
    #: the clutches load the substrate spring k_s (docs/substrate.md); False: the paper's model
    compliant_substrate: bool = False


@dataclass(frozen=True)
class Params:
    """Model parameters in SI units. Defaults: Table 1 of the paper with the printed scales.

    ``Gamma`` and ``kBT`` default to the values implied by Appendix A's printed scales
    (l0 = 1.76392 nm, f = 2.33854 pN); Table 1's literal Gamma = 893 kBT s/um^2 is the preset
    ``table1_literal`` (see docs/paper_deviations.md). ``N_c = 4`` and ``v_u = 2 v0`` are the
    Fig. 3a inset point. ``k_s`` is an assumption (1 pN/nm). ``compliant_substrate`` (default
    False: the paper's rigid substrate) puts the substrate spring k_s in series with the
    clutches (docs/substrate.md).
    """

    N_m: float = 100.0
    N_c: float = 4.0
    v_u: float = 1.23475e-6
    v_b: float = 0.2256e-6
    omega_a: float = 40.0
    omega_d0: float = 350.0
    k_on: float = 1.0
    k_off: float = 0.1
    f_s: float = 4.96e-12
    f_d: float = 2.4e-12
    F_b: float = 6.25e-12
    kappa_m: float = 0.3e-3
    kappa_c: float = 0.03144e-3
    Gamma: float = 3.7879e-6
    kBT: float = 4.1250e-21
    sigma: float = 5.5e-9
    k_s: float = 1.0e-3
    compliant_substrate: bool = False

    def __post_init__(self) -> None:
        for spec in _SPECS:
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_mapping(
        cls,
        values: Mapping[str, Any],
        base: Params | None = None,
        ignore: Iterable[str] = NON_MODEL_KEYS,
    ) -> Params:
        """Build from a name -> value mapping on top of ``base`` (defaults if None).

        Keys in ``ignore`` are skipped; any other unknown key raises :class:`ParameterError`.
        """
        ignore = set(ignore)
        unknown = [k for k in values if k not in PARAM_SPECS and k not in ignore]
        if unknown:
            raise ParameterError(
                f"unknown parameter {unknown[0]!r}; known: {', '.join(PARAM_SPECS)}"
            )
        chosen = {k: v for k, v in values.items() if k in PARAM_SPECS}
        return dataclasses.replace(base or cls(), **chosen)

    def replace(self, **changes: Any) -> Params:
        """A copy with some parameters changed (validated; unknown names refused)."""
        return self.from_mapping(changes, base=self, ignore=())

    def to_dict(self) -> dict[str, float | bool]:
        """All parameters as plain floats, SI units (``compliant_substrate`` as a bool)."""
        return {
            name: (bool(getattr(self, name)) if spec.boolean else float(getattr(self, name)))
            for name, spec in PARAM_SPECS.items()
        }

    # -- scales and dimensionless form (Appendix A) -----------------------------------
    @property
    def l0(self) -> float:
        """Length scale sqrt(kBT / (omega_d0 Gamma)) [m]."""
        return math.sqrt(self.kBT / (self.omega_d0 * self.Gamma))

    @property
    def tau(self) -> float:
        """Time scale 1 / omega_d0 [s]."""
        return 1.0 / self.omega_d0

    @property
    def v0(self) -> float:
        """Velocity scale l0 / tau [m/s]."""
        return self.l0 / self.tau

    @property
    def f(self) -> float:
        """Force scale kBT / l0 [N]."""
        return self.kBT / self.l0

    @property
    def Omega(self) -> float:
        """Motor turnover (duty) ratio omega_a / (omega_a + omega_d0)."""
        return self.omega_a / (self.omega_a + self.omega_d0)

    def dimensionless(self) -> Dimensionless:
        """Appendix A's tilde parameters, with the scales computed from these parameters."""
        l0, tau, f = self.l0, self.tau, self.f
        v0 = l0 / tau
        return Dimensionless(
            N_m=self.N_m,
            N_c=self.N_c,
            omega=self.omega_a * tau,
            v_u=self.v_u / v0,
            v_b=self.v_b / v0,
            k_on=self.k_on * tau,
            k_off=self.k_off * tau,
            f_s=self.f_s / f,
            f_d=self.f_d / f,
            F_b=self.F_b / f,
            kappa_m=self.kappa_m * l0 / f,
            kappa_c=self.kappa_c * l0 / f,
            sigma=self.sigma / l0,
            l0=l0,
            tau=tau,
            v0=v0,
            f=f,
            k_s=self.k_s * l0 / f,
            compliant_substrate=self.compliant_substrate,
        )

    @classmethod
    def table1_literal(cls) -> Params:
        """Table 1 with Gamma = 893 kBT s/um^2 taken literally (l0 = 1.7887 nm)."""
        p = cls()
        return p.replace(Gamma=893.0 * p.kBT / _UM2)


# -- command-line overrides and ROS 2 parameter files ----------------------------------------

#: How a switch may be written in a ``name=value`` override (YAML 1.2's spellings).
_BOOL_TEXT = {
    "true": True,
    "True": True,
    "TRUE": True,
    "false": False,
    "False": False,
    "FALSE": False,
}


def parse_overrides(items: Iterable[str]) -> dict[str, float | bool]:
    """Parse ``name=value`` strings (SI units; a switch ``true``/``false``) into a dict; errors
    name the bad item."""
    out: dict[str, float | bool] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"override {item!r} is not of the form name=value")
        if name not in PARAM_SPECS:
            raise ParameterError(f"unknown parameter {name!r}; known: {', '.join(PARAM_SPECS)}")
        if PARAM_SPECS[name].boolean:
            if text.strip() not in _BOOL_TEXT:
                raise ParameterError(f"{name}: {text!r} is not true or false")
            out[name] = _BOOL_TEXT[text.strip()]
            continue
        try:
            value = float(text)
        except ValueError:
            raise ParameterError(f"{name}: {text!r} is not a number") from None
        out[name] = PARAM_SPECS[name].check(value)
    return out


def read_params_file(path: str | Path, node_name: str = "sim_node") -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file and return its ``ros__parameters`` as one dict.

    Sections for ``/**`` apply first, then one named ``node_name`` (with or without a leading
    slash) overrides them, as rcl does. Raises :class:`ParameterError` with the file name.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {str(path)!r}: {exc.strerror}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: expected a mapping of node names to ros__parameters")
    merged: dict[str, Any] = {}
    order = sorted(doc, key=lambda k: 0 if str(k) == "/**" else 1)
    found = False
    for key in order:
        if str(key) not in ("/**", node_name, "/" + node_name):
            continue
        section = doc[key]
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParameterError(f"{path}: section {key!r} has no 'ros__parameters' mapping")
        merged.update(section["ros__parameters"])
        found = True
    if not found:
        raise ParameterError(f"{path}: no '/**' or '{node_name}' section with ros__parameters")
    return merged


def config_dirs() -> list[Path]:
    """Where presets are looked up, in order (existing directories only):

    1. ``share/mc_ros/config`` of the package prefix in the ament index (colcon install, or a
       pip install with ``AMENT_PREFIX_PATH`` set);
    2. ``share/mc_ros/config`` under ``sys.prefix`` (a plain ``pip install .`` puts the
       ``data_files`` there);
    3. ``config/`` of the source tree (editable install, a checkout).
    """
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("mc_ros")) / "config")
    except Exception:  # noqa: BLE001 - ament index absent or package not indexed
        pass
    dirs.append(Path(sys.prefix) / "share" / "mc_ros" / "config")
    dirs.append(Path(__file__).resolve().parents[2] / "config")
    out: list[Path] = []
    for d in dirs:
        if d.is_dir() and d.resolve() not in [o.resolve() for o in out]:
            out.append(d)
    return out


def list_presets() -> list[str]:
    """Names of the presets shipped in config/ (file stems)."""
    names: set[str] = set()
    for d in config_dirs():
        names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def preset_path(name_or_path: str | Path) -> Path:
    """Resolve a preset name (e.g. ``table1_literal``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    for d in config_dirs():
        cand = d / f"{p.name}.yaml" if p.suffix == "" else d / p.name
        if cand.exists():
            return cand
    presets = list_presets()
    if not presets:
        raise ParameterError(
            f"no parameter file or preset {str(name_or_path)!r}: no presets are installed "
            f"(looked in share/mc_ros/config of the ament index and of {sys.prefix}, and in "
            "the source tree's config/)"
        )
    raise ParameterError(
        f"no parameter file or preset {str(name_or_path)!r}; presets: {', '.join(presets)}"
    )


def load_params(
    params_file: str | Path | None = None,
    overrides: Iterable[str] = (),
    node_name: str = "sim_node",
) -> tuple[Params, dict[str, Any]]:
    """Parameters from an optional YAML file (or preset name) and ``name=value`` overrides.

    Returns the validated :class:`Params` and the non-model settings found in the file.
    """
    values: dict[str, Any] = {}
    if params_file is not None:
        path = preset_path(params_file)
        values = read_params_file(path, node_name)
        try:
            base = Params.from_mapping(values)
        except ParameterError as exc:
            raise ParameterError(f"{path}: {exc}") from None
    else:
        base = Params()
    extra = {k: v for k, v in values.items() if k in NON_MODEL_KEYS}
    return base.replace(**parse_overrides(overrides)), extra
