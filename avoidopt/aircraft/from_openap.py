"""Aircraft models built from OpenAP's data, every number with its provenance.

``aircraft: openap:<type>`` (or ``openap:<type>/<engine>``, or a mapping
``{openap: <type>, engine: ..., configuration: ..., mass_fraction: ..., mass_kg: ...}``)
builds the same data a ``models/*.yaml`` file holds, the way ``models/b767-300.yaml`` was
derived by hand: OpenAP's fields where it has them (mass limits, wing, clean drag polar,
flap geometry, engines, VMO, MMO, ceiling), engineering estimates where it has none, each
estimate with its derivation. :func:`openap_model` returns the data and a provenance per
field; ``avoidopt aircraft openap:a320`` prints both as YAML to save and edit.

Configurations: ``clean`` (default), ``approach`` (flaps 15 deg) and ``landing`` (flaps
35 deg, gear down). Their drag increments are OpenAP's own (McCormick's flap drag and
Obert's span-efficiency change, Mair and Birdsall's gear drag, as ``openap.drag`` computes
them); their lift increments and flap placard speeds are estimates.
"""

from __future__ import annotations

import math
from typing import Any

from avoidopt.errors import AircraftError, Problem

KT_MPS = 0.514444
"""One knot in m/s."""
MASS_FRACTION = 0.5
"""Default mass: OEW plus this fraction of (MTOW - OEW)."""
CL0_CLEAN = 0.20
"""Zero-alpha lift coefficient of a cambered supercritical wing, clean (estimate; the
B767 file's value)."""
ALPHA_MIN_DEG = -5.0
"""Smallest angle of attack allowed (estimate; the B767 file's)."""
STALL_MARGIN = 0.8
"""The largest angle of attack allowed reaches this fraction of ``cl_max`` (the B767
file's 12 deg gives C_L = 1.18 = 0.79 of 1.5)."""
DATCOM_MACH = 0.4
"""Mach number at which the DATCOM lift slope is taken (low-altitude avoidance speeds)."""
TAPER = 0.25
"""Wing taper ratio assumed to turn OpenAP's quarter-chord sweep into half-chord sweep."""

CONFIGURATIONS: dict[str, dict[str, Any]] = {
    "clean": {"flap_deg": 0.0, "gear": False, "cl_max": 1.5, "dcl0": 0.0, "vfe_kt": None},
    "approach": {"flap_deg": 15.0, "gear": False, "cl_max": 2.0, "dcl0": 0.45,
                 "vfe_kt": 200.0},
    "landing": {"flap_deg": 35.0, "gear": True, "cl_max": 2.4, "dcl0": 0.85,
                "vfe_kt": 170.0},
}
"""Per configuration: flap deflection (deg, estimate), gear down, ``cl_max`` and the
lift increment at zero alpha (estimates: typical of slotted flaps), and the flap placard
speed VFE (kt CAS, estimate) that replaces VMO."""


def parse_ref(ref: str | dict[str, Any]) -> dict[str, Any] | None:
    """The OpenAP request in an aircraft reference, or None when it is not one."""
    if isinstance(ref, dict):
        if "openap" not in ref:
            return None
        allowed = {"openap", "engine", "configuration", "mass_fraction", "mass_kg", "vmo_kt"}
        unknown = sorted(set(ref) - allowed)
        if unknown:
            raise AircraftError([Problem("<aircraft>", unknown[0], "unknown key (an OpenAP "
                                         f"aircraft takes {', '.join(sorted(allowed))})")])
        kinds = {"openap": str, "engine": str, "configuration": str,
                 "mass_fraction": (int, float), "mass_kg": (int, float),
                 "vmo_kt": (int, float)}
        for key, value in ref.items():
            if value is not None and (not isinstance(value, kinds[key])
                                      or isinstance(value, bool)):
                raise AircraftError([Problem("<aircraft>", key, f"must be a "
                                             f"{'text' if kinds[key] is str else 'number'},"
                                             f" got {value!r}")])
        return dict(ref)
    if not ref.startswith("openap:"):
        return None
    code, _, engine = ref.removeprefix("openap:").partition("/")
    return {"openap": code, "engine": engine or None}


def openap_model(code: str, engine: str | None = None, configuration: str = "clean",
                 mass_fraction: float = MASS_FRACTION, mass_kg: float | None = None,
                 vmo_kt: float | None = None) -> tuple[dict[str, Any], dict[str, str]]:
    """Aircraft data (the ``models/*.yaml`` form) and each field's provenance, from OpenAP.

    Args:
        code: OpenAP type code (``a320``, ``b738``; ``openap.prop.available_aircraft()``).
        engine: Engine name (default: OpenAP's default engine of the type).
        configuration: ``clean``, ``approach`` or ``landing``.
        mass_fraction: Mass as OEW + this fraction of (MTOW - OEW).
        mass_kg: The mass itself (kg), instead of the fraction.
        vmo_kt: VMO (kt CAS) where OpenAP gives none, or to override it.

    Raises:
        AircraftError: Unknown type, engine or configuration, or a mass out of range.
    """
    from openap import prop

    where = f"openap:{code}"
    code = code.lower()
    if code not in prop.available_aircraft():
        raise AircraftError([Problem(where, "", f"OpenAP has no aircraft {code!r} (it has "
                                     f"{', '.join(prop.available_aircraft())})")])
    if configuration not in CONFIGURATIONS:
        raise AircraftError([Problem(where, "configuration", f"must be one of "
                                     f"{', '.join(CONFIGURATIONS)}, got {configuration!r}")])
    ac = prop.aircraft(code)
    src = f"OpenAP {code}.yml"
    lim, wing = ac["limits"], ac["wing"]
    polar = "drag" if "drag" in ac else "clean"  # b739's file names its polar "clean"
    prov: dict[str, str] = {}

    def put(path: str, value: Any, why: str) -> Any:
        prov[path] = why
        return value

    eng_name = engine or ac["engine"]["default"]
    try:
        eng = prop.engine(eng_name)
    except Exception as exc:  # OpenAP raises bare errors for unknown names
        options = ac["engine"].get("options") or []
        options = sorted(set(options.values() if isinstance(options, dict) else options))
        raise AircraftError([Problem(where, "engine", f"OpenAP has no engine {eng_name!r} "
                                     f"({type(exc).__name__}); the type's options: "
                                     f"{', '.join(options)}")]) from None
    oew, mtow = float(lim["OEW"]), float(lim["MTOW"])
    if mass_kg is None:
        if not 0.0 <= mass_fraction <= 1.0:
            raise AircraftError([Problem(where, "mass_fraction", "must be within [0, 1]")])
        mass = put("mass_kg", oew + mass_fraction * (mtow - oew),
                   f"estimate: OEW {oew:.0f} + {mass_fraction:g} x (MTOW {mtow:.0f} - OEW) "
                   f"kg ({src} limits)")
    else:
        if not oew <= mass_kg <= mtow:
            raise AircraftError([Problem(where, "mass_kg", f"{mass_kg:g} kg is outside OEW "
                                         f"{oew:.0f} .. MTOW {mtow:.0f} kg")])
        mass = put("mass_kg", float(mass_kg), "given")
    area, span = float(wing["area"]), float(wing["span"])
    aspect = span**2 / area
    cfg = CONFIGURATIONS[configuration]
    cd0, k, cd0_why, k_why = _polar(ac, cfg, aspect, src, polar)
    sweep_c4 = math.radians(float(wing["sweep"]))
    tan_c2 = math.tan(sweep_c4) - (4.0 / aspect) * 0.25 * (1 - TAPER) / (1 + TAPER)
    beta = math.sqrt(1.0 - DATCOM_MACH**2)
    cl_alpha = 2 * math.pi * aspect / (2 + math.sqrt(4 + (aspect * beta / 0.95) ** 2
                                                     * (1 + tan_c2**2 / beta**2)))
    cl0 = CL0_CLEAN + cfg["dcl0"]
    cl_max = cfg["cl_max"]
    alpha_max = math.floor(math.degrees((STALL_MARGIN * cl_max - cl0) / cl_alpha))
    if vmo_kt is not None:
        vmo, vmo_why = float(vmo_kt), "given"
    elif cfg["vfe_kt"] is not None:
        vmo, vmo_why = cfg["vfe_kt"], f"estimate: flap placard speed VFE, {configuration}"
    elif lim.get("VMO") is None:
        raise AircraftError([Problem(where, "limits.vmo_kt", f"OpenAP gives no VMO for the "
                                     f"{ac['aircraft']}: give one, as in aircraft: "
                                     f"{{openap: {code}, vmo_kt: ...}}")])
    else:
        vmo, vmo_why = float(lim["VMO"]), f"{src} limits.VMO"
    data = {
        "id": f"openap-{code}" + (f"-{eng_name}" if engine else "")
        + ("" if configuration == "clean" else f"-{configuration}"),
        "name": f"{ac['aircraft']} / {ac['engine']['number']} x {eng_name}, {configuration}",
        "mass_kg": mass,
        "wing_area_m2": put("wing_area_m2", area, f"{src} wing.area"),
        "wing_span_m": put("wing_span_m", span, f"{src} wing.span"),
        "aerodynamics": {
            "cd0": put("aerodynamics.cd0", round(cd0, 6), cd0_why),
            "k_induced": put("aerodynamics.k_induced", round(k, 6), k_why),
            "cl0": put("aerodynamics.cl0", cl0, f"estimate: clean {CL0_CLEAN}"
                       + (f" + flaps {cfg['dcl0']}" if cfg["dcl0"] else "")),
            "cl_alpha_per_rad": put(
                "aerodynamics.cl_alpha_per_rad", round(cl_alpha, 4),
                f"estimate: DATCOM lift slope, aspect ratio {aspect:.2f}, half-chord sweep "
                f"{math.degrees(math.atan(tan_c2)):.1f} deg (quarter-chord "
                f"{wing['sweep']} deg, taper {TAPER}), M = {DATCOM_MACH}"),
            "cl_max": put("aerodynamics.cl_max", cl_max,
                          f"estimate: maximum lift coefficient, {configuration}"),
        },
        "engine": {
            "model": put("engine.model", eng_name, f"{src} engine.default"
                         if engine is None else "given"),
            "count": put("engine.count", int(ac["engine"]["number"]), f"{src} engine.number"),
            "max_thrust_n": put("engine.max_thrust_n", float(eng["max_thrust"]),
                                f"OpenAP engines.csv {eng_name} max_thrust (static, sea "
                                "level, per engine)"),
            "bypass_ratio": put("engine.bypass_ratio", float(eng["bpr"]),
                                f"OpenAP engines.csv {eng_name} bpr"),
        },
        "limits": {
            "alpha_min_deg": put("limits.alpha_min_deg", ALPHA_MIN_DEG, "estimate"),
            "alpha_max_deg": put("limits.alpha_max_deg", float(alpha_max),
                                 f"estimate: C_L({alpha_max} deg) <= {STALL_MARGIN} cl_max"),
            "vmo_kt": put("limits.vmo_kt", vmo, vmo_why),
            "mmo": put("limits.mmo", float(lim["MMO"]), f"{src} limits.MMO"),
            "ceiling_m": put("limits.ceiling_m", float(lim["ceiling"]),
                             f"{src} limits.ceiling"),
        },
    }
    return data, prov


def _polar(ac: dict[str, Any], cfg: dict[str, Any], aspect: float, src: str, polar: str
           ) -> tuple[float, float, str, str]:
    """``cd0``, ``k`` and their provenance in configuration ``cfg`` (OpenAP's increments)."""
    drag, area, mtow = ac[polar], float(ac["wing"]["area"]), float(ac["limits"]["MTOW"])
    cd0, k = float(drag["cd0"]), float(drag["k"])
    cd0_why, k_why = f"{src} {polar}.cd0", f"{src} {polar}.k: C_D = cd0 + k C_L^2"
    if cfg["flap_deg"]:
        flaps = ac["flaps"]
        s2 = math.sin(math.radians(cfg["flap_deg"])) ** 2
        d_flap = flaps["lambda_f"] * flaps["cf/c"] ** 1.38 * flaps["Sf/S"] * s2
        cd0 += d_flap
        cd0_why += (f" + flaps {cfg['flap_deg']:g} deg {d_flap:.4f} (McCormick Eq. 3.45, "
                    f"{src} flaps, as openap.drag)")
        de = (0.0046 if ac["engine"]["mount"] == "rear" else 0.0026) * cfg["flap_deg"]
        k = 1.0 / (1.0 / k + math.pi * aspect * de)
        k_why += f", flaps {cfg['flap_deg']:g} deg (Obert Fig. 27.38/39, as openap.drag)"
    if cfg["gear"]:
        d_gear = mtow * 9.80665 / area * 3.16e-5 * mtow ** (-0.215)
        cd0 += d_gear
        cd0_why += f" + gear {d_gear:.4f} (Mair and Birdsall Eq. 6.1, as openap.drag)"
    return cd0, k, cd0_why, k_why


def to_yaml(data: dict[str, Any], prov: dict[str, str]) -> str:
    """The model as an aircraft YAML file, each number's provenance as its comment."""
    lines = [f"# {data['name']}: built from OpenAP by avoidopt (avoidopt aircraft).",
             "# Save this file and name it in a scenario's `aircraft:` to edit it."]

    def emit(d: dict[str, Any], prefix: str, indent: int) -> None:
        for key, value in d.items():
            path = f"{prefix}{key}"
            pad = "  " * indent
            if isinstance(value, dict):
                lines.append(f"{pad}{key}:")
                emit(value, path + ".", indent + 1)
                continue
            text = f"{pad}{key}: {value!r}" if isinstance(value, str) else f"{pad}{key}: {value}"
            lines.append(f"{text:<34} # {prov[path]}" if path in prov else text)

    emit(data, "", 0)
    return "\n".join(lines) + "\n"
