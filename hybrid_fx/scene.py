"""Scene files (TOML): frozen dataclasses, loading and validation.

Everything a run needs is checked here, before any mesh is built or any file written, and
without any collective call: every rank loads the scene itself and reaches the same verdict.
A bad value raises :class:`SceneError` naming the file, the field, what was expected and
what was given. Lengths are cm, times us, velocities cm/us unless a unit is written.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_fx.materials import (
    FIELD_DIMENSIONS,
    LIBRARY,
    POSITIVE_FIELDS,
    TILLOTSON_DIMENSIONS,
    TULER_BUTCHER_DIMENSIONS,
    DamageLaw,
    EOSKind,
    Material,
    TableSource,
    TulerButcher,
    derive,
)
from hybrid_fx.sesame import SesameError
from hybrid_fx.shapes import (
    REST,
    Body,
    Cylinder,
    Plate,
    Sphere,
    Velocity,
    bodies_overlap,
    thinnest_dimension,
)
from hybrid_fx.tillotson import TillotsonConstants
from hybrid_fx.units import Dimension, UnitError, parse_quantity

__all__ = ["Body", "Cylinder", "Numerics", "Plate", "Scene", "SceneError", "Sphere", "Velocity",
           "bodies_overlap", "load_scene", "parse_scene"]


class SceneError(ValueError):
    """A scene file value that cannot be used.

    Attributes:
        file: The scene file.
        field: Dotted path of the field (``bodies[1].thickness``).
        expected: What the field must be.
        given: What the file holds.
    """

    def __init__(self, file: str, field: str, expected: str, given: object):
        self.file, self.field, self.expected, self.given = file, field, expected, given
        super().__init__(f"{file}: {field}: expected {expected}, given {given!r}")


#: Time-integration schemes (numerics.scheme): kick-drift-kick, or a PETSc RK type whose
#: stability interval the step control knows (hybrid_fx.solvers.integrator).
SCHEMES = ("kdk", "1fe", "2a", "3", "3bs", "4")

#: Meshes of spheres and cylinders (resolution.curved_bodies): hybrid_fx.geometry.lattice
#: or the block-structured ones of hybrid_fx.geometry.bodies.
CURVED_BODIES = ("lattice", "blocks")

#: Reference-density choices (numerics.density): the eq 4 kernel; max(eq 4, rho0 / det F)
#: with F the least-squares deformation gradient of the reference bonds; or eq 4 corrected to
#: be exact under every affine deformation with the same F (docs/method.md).
DENSITY_MODELS = ("kernel", "deformation_gradient", "affine_corrected")

#: Where bodies meet (numerics.contact_surface): eq 5 between every pair of particles of two
#: bodies, from 2 h apart; or at their cells' faces, boundary corners of two bodies that
#: together make one whole corner passing to coincidence (hybrid_fx.particles.cell_faces).
CONTACT_SURFACES = ("particles", "cell_faces")

#: Where the viscosity (eq 27) acts (numerics.viscosity_update): as forces in the rates, with
#: the viscous rate bound on the step, or as a limited pair relaxation within each kick of
#: kick-drift-kick, with no bound (hybrid_fx.particles.viscous_relaxation).
VISCOSITY_UPDATES = ("rates", "kick")


@dataclass(frozen=True)
class Numerics:
    """Integrator and dissipation settings.

    Attributes:
        cfl: Courant number on the wave bound of the adaptive step [-] (0 < cfl <= 1).
        scheme: "kdk" (kick-drift-kick, one evaluation per step) or a PETSc TS
            Runge-Kutta type (``-ts_rk_type``): one of :data:`SCHEMES`.
        viscous_safety: Fraction of the scheme's stability limit for the explicit viscosity
            that the step uses [-] (0 < viscous_safety <= 1; docs/stability.md).
        viscosity_linear: Linear numerical viscosity coefficient (eq 27, C0 term) of every
            pair but eq 5's [-]: the bodies' own pairs.
        viscosity_linear_contact: The same for eq 5's pairs, where bodies (and debris) meet
            [-]. The first contact's damping keeps the lattice next to a fast contact from
            buckling; inside the bodies 0.05 leaves the shocks' heat and the releases'
            tension as they should be (docs/method.md, "The linear viscosity at 0.05").
        viscosity_quadratic: Quadratic numerical viscosity coefficient (C1 term) [-].
        conduction: Numerical conduction coefficient (eq 30) [-].
        contact_stiffening: gamma of the stiffened eq 5 kernel, g(q) = (1 - q)
            + gamma (1/q - 1)^2 / 2 at q = r / 2h [-] (0, the default: eq 5 as printed;
            :func:`hybrid_fx.particles.kernels.contact_shape`, docs/method.md).
        contact_surface: Where bodies meet, one of :data:`CONTACT_SURFACES`: "cell_faces"
            (the default since 2026-12-25: boundary corners of two bodies whose cells number
            at most eight together take no eq 5 term and may meet as one corner, as the
            cells' faces do; :mod:`hybrid_fx.particles.cell_faces`, docs/method.md) or
            "particles" (eq 5 between every pair of particles of two bodies, so contact
            starts 2 h apart, 0.87 of a cell before the cells touch, and the faces creep).
        max_steps: Upper bound on steps; the run stops with an error when reached.
        energy_alarm: Relative drift of the total energy at which the run stops as diverged
            (checked every 100 steps; 0 turns the check off) [-].
        density: Reference density of the particles: "kernel" (the report's eq 4),
            "deformation_gradient" (max of eq 4 and rho0 / det F of the least-squares
            deformation gradient; exact under uniaxial strain) or "affine_corrected" (eq 4
            plus a correction from the same F: exact under every affine deformation, eq 4's
            stiffness against non-affine motion kept; the default, docs/method.md).
        viscosity_update: Where the viscosity acts, one of :data:`VISCOSITY_UPDATES`:
            "rates" (explicit forces, the step bounded by the viscous rate) or "kick" (a
            limited pair relaxation within each kick; needs scheme "kdk"; no viscous step
            bound, so ``viscous_safety`` does not apply).
        step_bins: The largest power-of-two step bin per particle [-] (0, the default: one
            global step for every particle; k: a particle may step up to 2^k times the
            finest step; needs scheme "kdk" and viscosity_update "rates";
            docs/step_bins.md).
    """

    cfl: float = 0.4
    scheme: str = "kdk"
    viscous_safety: float = 0.6
    viscosity_linear: float = 0.05
    viscosity_linear_contact: float = 0.25
    viscosity_quadratic: float = 1.0
    conduction: float = 0.1
    contact_stiffening: float = 0.0
    contact_surface: str = "cell_faces"
    max_steps: int = 1_000_000
    energy_alarm: float = 0.25
    density: str = "affine_corrected"
    viscosity_update: str = "rates"
    step_bins: int = 0


#: The largest step bin a scene may ask for (a cycle of 2^10 finest steps).
MAX_STEP_BINS = 10


@dataclass(frozen=True)
class Scene:
    """A validated scene.

    Attributes:
        file: The file it came from.
        name: Scene name (output folder default).
        end_time: Simulated time [us].
        output_interval: Time between XDMF frames [us].
        cell_size: Target hex edge length [cm].
        bodies: The bodies, in file order.
        materials: Materials used by the bodies, by name.
        numerics: Integrator settings.
        roles: Per body, "wall" (the last plate: the spacecraft wall), "layer" (the plates
            in front of it, front to back) or "projectile" (every other body).
        curved_bodies: How spheres and cylinders are meshed: "lattice" (cubes of the cell
            size cut from a lattice, a stepped surface; the default) or "blocks" (block-
            structured, following the surface, cells of uneven size);
            ``resolution.curved_bodies``.
    """

    file: str
    name: str
    end_time: float
    output_interval: float
    cell_size: float
    bodies: tuple[Body, ...]
    materials: dict[str, Material] = field(hash=False)
    numerics: Numerics = Numerics()
    roles: tuple[str, ...] = ()
    curved_bodies: str = "lattice"


_TOP_KEYS = {"scene", "output", "resolution", "numerics", "materials", "bodies", "shield",
             "projectile"}
_PLATE_KEYS = {"name", "type", "material", "thickness", "size", "center", "normal",
               "in_plane_x", "velocity"}
_SPHERE_KEYS = {"name", "type", "material", "diameter", "mass", "center", "velocity"}
_CYLINDER_KEYS = {"name", "type", "material", "diameter", "inner_diameter", "length", "axis",
                  "center", "velocity"}


class _Reader:
    """Typed access to a TOML mapping that records the field path for error messages."""

    def __init__(self, file: str):
        self.file = file

    def fail(self, path: str, expected: str, given: object) -> SceneError:
        return SceneError(self.file, path, expected, given)

    def table(self, data: Any, path: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(data, dict):
            raise self.fail(path, "a table", data)
        for key in data:
            if key not in allowed:
                raise self.fail(f"{path}.{key}" if path else key,
                                f"one of the known keys {sorted(allowed)}", key)
        for key in sorted(required):
            if key not in data:
                raise self.fail(f"{path}.{key}" if path else key, "this key (missing)", None)
        return data

    def quantity(self, value: Any, path: str, dim: Dimension, *, positive: bool = True,
                 nonnegative: bool = False) -> float:
        try:
            x = parse_quantity(value, dim)
        except UnitError as err:
            raise self.fail(path, str(err), value) from None
        if not math.isfinite(x):
            raise self.fail(path, "a finite value", value)
        if positive and not nonnegative and x <= 0:
            raise self.fail(path, f"a positive {dim.name.lower()}", value)
        if nonnegative and x < 0:
            raise self.fail(path, f"a non-negative {dim.name.lower()}", value)
        return x

    def vector(self, value: Any, path: str, dim: Dimension, *, unit: bool = False
               ) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(path, "a list of 3 values", value)
        v = [self.quantity(c, f"{path}[{k}]", dim, positive=False) for k, c in enumerate(value)]
        if unit:
            norm = math.sqrt(sum(c * c for c in v))
            if norm == 0:
                raise self.fail(path, "a non-zero direction", value)
            v = [c / norm for c in v]
        return (v[0], v[1], v[2])

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, "a non-empty string", value)
        return value

    def number(self, value: Any, path: str, lo: float, hi: float, *, integer: bool = False
               ) -> float:
        ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
        if isinstance(value, bool) or not ok_type or not (lo <= value <= hi):
            kind = "an integer" if integer else "a number"
            raise self.fail(path, f"{kind} in [{lo}, {hi}]", value)
        return value


def _materials(r: _Reader, data: Any) -> dict[str, Material]:
    out = dict(LIBRARY)
    if data is None:
        return out
    r.table(data, "materials", set(data) if isinstance(data, dict) else set(), set())
    for name, spec in data.items():
        path = f"materials.{name}"
        r.table(spec, path, {"base", "damage_law", "eos", "tillotson", "tuler_butcher",
                             *FIELD_DIMENSIONS}, {"base"})
        base = r.string(spec["base"], f"{path}.base")
        if base not in LIBRARY:
            raise r.fail(f"{path}.base", f"a library material {sorted(LIBRARY)}", base)
        overrides: dict[str, object] = {}
        for key, value in spec.items():
            if key == "base":
                continue
            if key == "eos":
                if isinstance(value, dict):
                    overrides["eos"], overrides["eos_table"] = EOSKind.TABLE, _eos_table(
                        r, value, f"{path}.eos")
                    continue
                kinds = [kind.value for kind in EOSKind if kind is not EOSKind.TABLE]
                if value not in kinds:
                    raise r.fail(f"{path}.eos", f"one of {kinds}, or a table "
                                 "{ table = \"FILE\", id = N }", value)
                overrides[key] = EOSKind(value)
                continue
            if key == "tillotson":
                overrides[key] = _tillotson(r, value, f"{path}.tillotson",
                                            LIBRARY[base].tillotson)
                continue
            if key == "tuler_butcher":
                overrides[key] = _tuler_butcher(r, value, f"{path}.tuler_butcher")
                continue
            if key == "damage_law":
                laws = [law.value for law in DamageLaw]
                if value not in laws:
                    raise r.fail(f"{path}.damage_law", f"one of {laws}", value)
                overrides[key] = DamageLaw(value)
                continue
            overrides[key] = r.quantity(value, f"{path}.{key}", FIELD_DIMENSIONS[key],
                                        positive=key in POSITIVE_FIELDS, nonnegative=
                                        key not in POSITIVE_FIELDS)
        if overrides.get("damage_steps", 1.0) < 1.0:  # type: ignore[operator]
            raise r.fail(f"{path}.damage_steps", "a number of steps >= 1",
                         spec["damage_steps"])
        law = overrides.get("damage_law", LIBRARY[base].damage_law)
        if law is DamageLaw.TULER_BUTCHER and overrides.get(
                "tuler_butcher", LIBRARY[base].tuler_butcher) is None:
            raise r.fail(f"{path}.damage_law", f"a [{path}.tuler_butcher] table with "
                         f"{list(TULER_BUTCHER_DIMENSIONS)} (no library material has them)",
                         "tuler_butcher")
        eos = overrides.get("eos", LIBRARY[base].eos)
        if eos is EOSKind.TILLOTSON and overrides.get("tillotson",
                                                      LIBRARY[base].tillotson) is None:
            raise r.fail(f"{path}.eos", f"a base with Tillotson constants or a "
                         f"[{path}.tillotson] table with all of {list(TILLOTSON_DIMENSIONS)}",
                         "tillotson")
        out[name] = derive(LIBRARY[base], name=name, **overrides)
        if out[name].eos is EOSKind.TABLE:
            # Read and convert the table now, before any collective (cached for the run).
            try:
                out[name].reference_table()
            except SesameError as err:
                raise r.fail(f"{path}.eos.table", str(err), spec["eos"]["table"]) from None
    return out


def with_absolute_table_paths(data: dict, folder: Path) -> dict:
    """A copy of a scene mapping whose EOS table paths are absolute (relative to ``folder``).

    For a scene written elsewhere (a study's variants); entries that are not well formed
    are left as they are, for :func:`parse_scene` to report.
    """
    out = copy.deepcopy(data)
    mats = out.get("materials")
    for spec in mats.values() if isinstance(mats, dict) else ():
        eos = spec.get("eos") if isinstance(spec, dict) else None
        if isinstance(eos, dict) and isinstance(eos.get("table"), str):
            eos["table"] = str((folder / eos["table"]).resolve())
    return out


def _eos_table(r: _Reader, data: dict, path: str) -> TableSource:
    """``{ table = "FILE", id = N }``: FILE relative to the scene file's folder."""
    r.table(data, path, {"table", "id"}, {"table", "id"})
    file = r.string(data["table"], f"{path}.table")
    material_id = r.number(data["id"], f"{path}.id", 1, 10**9, integer=True)
    base = Path(r.file).parent if not r.file.startswith("<") else Path.cwd()
    full = Path(file) if Path(file).is_absolute() else base / file
    if not full.is_file():
        raise r.fail(f"{path}.table", "an existing SESAME ASCII file (a path relative to the "
                     "scene file)", str(full))
    return TableSource(path=str(full), material_id=int(material_id))


def _tillotson(r: _Reader, data: Any, path: str, base: TillotsonConstants | None
               ) -> TillotsonConstants:
    """Tillotson constants: the base material's with the given ones replaced."""
    required = set() if base is not None else set(TILLOTSON_DIMENSIONS)
    r.table(data, path, set(TILLOTSON_DIMENSIONS), required)
    given = {key: r.quantity(value, f"{path}.{key}", TILLOTSON_DIMENSIONS[key],
                             positive=key in {"A", "E0"}, nonnegative=key not in {"A", "E0"})
             for key, value in data.items()}
    merged = {**(asdict(base) if base is not None else {}), **given}
    if not merged["E_cv"] > merged["E_iv"]:
        raise r.fail(f"{path}.E_cv", f"more than E_iv = {merged['E_iv']:g} Mbar*cm3/g",
                     data.get("E_cv", merged["E_cv"]))
    return TillotsonConstants(**merged)


def _tuler_butcher(r: _Reader, data: Any, path: str) -> TulerButcher:
    """Tuler-Butcher constants, all three given (threshold with its unit, bare K)."""
    r.table(data, path, set(TULER_BUTCHER_DIMENSIONS), set(TULER_BUTCHER_DIMENSIONS))
    given = {key: r.quantity(data[key], f"{path}.{key}", dim, positive=key == "impulse",
                             nonnegative=key != "impulse")
             for key, dim in TULER_BUTCHER_DIMENSIONS.items()}
    return TulerButcher(**given)


def _velocity(r: _Reader, data: Any, path: str, target: Plate | None) -> Velocity:
    if data is None:
        return REST
    r.table(data, path, {"speed", "direction", "obliquity"}, {"speed"})
    speed = r.quantity(data["speed"], f"{path}.speed", Dimension.VELOCITY, nonnegative=True)
    if ("direction" in data) == ("obliquity" in data):
        raise r.fail(path, "exactly one of 'direction' or 'obliquity'", sorted(data))
    if "direction" in data:
        return Velocity(speed, r.vector(data["direction"], f"{path}.direction",
                                        Dimension.DIMENSIONLESS, unit=True))
    if target is None:
        raise r.fail(f"{path}.obliquity", "a plate earlier in the file to measure it from",
                     data["obliquity"])
    angle = r.quantity(data["obliquity"], f"{path}.obliquity", Dimension.ANGLE,
                       nonnegative=True)
    if angle >= math.pi / 2:
        raise r.fail(f"{path}.obliquity", "an angle below 90 deg", data["obliquity"])
    # Obliquity is measured from the target's normal; the shot travels against the normal
    # and tilts towards the plate's in-plane x axis.
    d = (-math.cos(angle) * np.asarray(target.normal)
         + math.sin(angle) * np.asarray(target.in_plane_x))
    return Velocity(speed, (float(d[0]), float(d[1]), float(d[2])))


def _perpendicular(n: tuple[float, float, float]) -> tuple[float, float, float]:
    """A deterministic unit vector perpendicular to ``n``."""
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    x = a - np.dot(a, n) * np.asarray(n)
    x /= np.linalg.norm(x)
    return (float(x[0]), float(x[1]), float(x[2]))


def _body(r: _Reader, data: Any, k: int, materials: dict[str, Material],
          target: Plate | None) -> Body:
    path = f"bodies[{k}]"
    if not isinstance(data, dict):
        raise r.fail(path, "a table", data)
    kind = data.get("type")
    if kind not in ("plate", "sphere", "cylinder"):
        raise r.fail(f"{path}.type", "'plate', 'sphere' or 'cylinder'", kind)
    name = r.string(data.get("name", f"body{k}"), f"{path}.name")
    if kind == "plate":
        d = r.table(data, path, _PLATE_KEYS, {"type", "material", "thickness", "size",
                                              "center"})
    elif kind == "cylinder":
        d = r.table(data, path, _CYLINDER_KEYS, {"type", "material", "center", "diameter",
                                                 "length", "axis"})
    else:
        d = r.table(data, path, _SPHERE_KEYS, {"type", "material", "center"})
    mat = r.string(d["material"], f"{path}.material")
    if mat not in materials:
        raise r.fail(f"{path}.material", f"a material in {sorted(materials)}", mat)
    center = r.vector(d["center"], f"{path}.center", Dimension.LENGTH)
    if kind == "plate":
        thickness = r.quantity(d["thickness"], f"{path}.thickness", Dimension.LENGTH)
        size = d["size"]
        if not isinstance(size, list) or len(size) != 2:
            raise r.fail(f"{path}.size", "a list of 2 lengths", size)
        sx, sy = (r.quantity(s, f"{path}.size[{j}]", Dimension.LENGTH) for j, s in
                  enumerate(size))
        normal = r.vector(d.get("normal", [0, 0, 1]), f"{path}.normal",
                          Dimension.DIMENSIONLESS, unit=True)
        if "in_plane_x" in d:
            x = np.asarray(r.vector(d["in_plane_x"], f"{path}.in_plane_x",
                                    Dimension.DIMENSIONLESS, unit=True))
            x = x - np.dot(x, normal) * np.asarray(normal)
            if np.linalg.norm(x) < 1e-8:
                raise r.fail(f"{path}.in_plane_x", "a direction not parallel to normal",
                             d["in_plane_x"])
            x /= np.linalg.norm(x)
            in_plane = (float(x[0]), float(x[1]), float(x[2]))
        else:
            in_plane = _perpendicular(normal)
        plate = Plate(name, mat, thickness, (sx, sy), center, normal, in_plane,
                      REST)
        vel = _velocity(r, d.get("velocity"), f"{path}.velocity", target or plate)
        return Plate(name, mat, thickness, (sx, sy), center, normal, in_plane, vel)
    if kind == "cylinder":
        return _cylinder(r, d, path, name, mat, center, target)
    if ("diameter" in d) == ("mass" in d):
        raise r.fail(path, "exactly one of 'diameter' or 'mass'", sorted(d))
    if "diameter" in d:
        radius = r.quantity(d["diameter"], f"{path}.diameter", Dimension.LENGTH) / 2
    else:
        mass = r.quantity(d["mass"], f"{path}.mass", Dimension.MASS)
        radius = (3 * mass / (4 * math.pi * materials[mat].density)) ** (1 / 3)
    vel = _velocity(r, d.get("velocity"), f"{path}.velocity", target)
    return Sphere(name, mat, radius, center, vel)


def _cylinder(r: _Reader, d: dict, path: str, name: str, mat: str,
              center: tuple[float, float, float], target: Plate | None) -> Cylinder:
    radius = r.quantity(d["diameter"], f"{path}.diameter", Dimension.LENGTH) / 2
    inner = (r.quantity(d["inner_diameter"], f"{path}.inner_diameter", Dimension.LENGTH) / 2
             if "inner_diameter" in d else 0.0)
    if inner >= radius:
        raise r.fail(f"{path}.inner_diameter", f"less than the diameter {2 * radius:.6g} cm",
                     d["inner_diameter"])
    length = r.quantity(d["length"], f"{path}.length", Dimension.LENGTH)
    axis = r.vector(d["axis"], f"{path}.axis", Dimension.DIMENSIONLESS, unit=True)
    vel = _velocity(r, d.get("velocity"), f"{path}.velocity", target)
    return Cylinder(name, mat, radius, inner, length, center, axis, vel)


def _numerics(r: _Reader, data: Any) -> Numerics:
    if data is None:
        return Numerics()
    keys = set(Numerics.__dataclass_fields__)
    r.table(data, "numerics", keys, set())
    base = Numerics()
    vals: dict[str, Any] = {}
    for key, value in data.items():
        path = f"numerics.{key}"
        if key == "scheme":
            vals[key] = r.string(value, path)
            if vals[key] not in SCHEMES:
                raise r.fail(path, f"one of {list(SCHEMES)}", value)
        elif key == "density":
            vals[key] = r.string(value, path)
            if vals[key] not in DENSITY_MODELS:
                raise r.fail(path, f"one of {list(DENSITY_MODELS)}", value)
        elif key == "viscosity_update":
            vals[key] = r.string(value, path)
            if vals[key] not in VISCOSITY_UPDATES:
                raise r.fail(path, f"one of {list(VISCOSITY_UPDATES)}", value)
        elif key == "contact_surface":
            vals[key] = r.string(value, path)
            if vals[key] not in CONTACT_SURFACES:
                raise r.fail(path, f"one of {list(CONTACT_SURFACES)}", value)
        elif key in ("cfl", "viscous_safety"):
            vals[key] = float(r.number(value, path, 1e-6, 1.0))
        elif key == "max_steps":
            vals[key] = int(r.number(value, path, 1, 10**12, integer=True))
        elif key == "step_bins":
            vals[key] = int(r.number(value, path, 0, MAX_STEP_BINS, integer=True))
        else:
            vals[key] = float(r.number(value, path, 0.0, 100.0))
    out = Numerics(**{**base.__dict__, **vals})
    if out.viscosity_update == "kick" and out.scheme != "kdk":
        raise r.fail("numerics.viscosity_update",
                     f"\"rates\" with scheme {out.scheme!r} (the kicks are kick-drift-kick's)",
                     out.viscosity_update)
    if out.step_bins > 0 and (out.scheme != "kdk" or out.viscosity_update != "rates"):
        raise r.fail("numerics.step_bins", f"0 with scheme {out.scheme!r} and viscosity_update "
                     f"{out.viscosity_update!r} (bins need \"kdk\" and \"rates\")",
                     out.step_bins)
    return out


def parse_scene(data: dict, file: str = "<scene>") -> Scene:
    """Validate a scene mapping (already read from TOML); local, no collectives.

    Args:
        data: The TOML document as a mapping.
        file: File name for error messages.

    Returns:
        The validated scene.

    Raises:
        SceneError: On any unknown, missing, mistyped or non-physical value.
    """
    r = _Reader(file)
    r.table(data, "", _TOP_KEYS, {"scene", "resolution"})
    top = r.table(data["scene"], "scene", {"name", "end_time"}, {"end_time"})
    name = r.string(top.get("name", Path(file).stem), "scene.name")
    end_time = r.quantity(top["end_time"], "scene.end_time", Dimension.TIME)
    out = r.table(data.get("output", {}), "output", {"interval"}, set())
    interval = (r.quantity(out["interval"], "output.interval", Dimension.TIME)
                if "interval" in out else end_time / 10)
    materials = _materials(r, data.get("materials"))
    forms = [k for k in ("bodies", "shield", "projectile") if k in data]
    if forms not in (["bodies"], ["shield", "projectile"]):
        raise r.fail("<file>", "either [[bodies]] or both [shield] and [projectile]", forms)
    if "bodies" in data:
        bodies = _bodies(r, data["bodies"], materials)
        cell_size = _cell_size(r, data["resolution"],
                               min(thinnest_dimension(b) for b in bodies))
        roles = _roles(bodies)
    else:
        from hybrid_fx.shield import shield_bodies

        bodies, roles, cell_size = shield_bodies(
            r, data["shield"], data["projectile"], materials,
            lambda thinnest: _cell_size(r, data["resolution"], thinnest))
    prefix = "bodies" if "bodies" in data else "shield/projectile body"
    names = [b.name for b in bodies]
    for k, n in enumerate(names):
        if n in names[:k]:
            raise r.fail(f"{prefix}[{k}].name", "a name not used by another body", n)
    for i in range(len(bodies)):
        for j in range(i):
            if bodies_overlap(bodies[i], bodies[j]):
                raise r.fail(f"{prefix}[{i}]", f"a body that does not overlap {prefix}[{j}] "
                             f"('{bodies[j].name}')", bodies[i].name)
    used = {b.material for b in bodies}
    curved = data["resolution"].get("curved_bodies", "lattice")
    if curved not in CURVED_BODIES:
        raise r.fail("resolution.curved_bodies", f"one of {list(CURVED_BODIES)}", curved)
    return Scene(file=file, name=name, end_time=end_time, output_interval=interval,
                 cell_size=cell_size, bodies=tuple(bodies),
                 materials={k: v for k, v in materials.items() if k in used},
                 numerics=_numerics(r, data.get("numerics")), roles=roles,
                 curved_bodies=curved)


def _bodies(r: _Reader, data: Any, materials: dict[str, Material]) -> list[Body]:
    if not isinstance(data, list) or not data:
        raise r.fail("bodies", "a non-empty array of tables ([[bodies]])", data)
    bodies: list[Body] = []
    target: Plate | None = None
    for k, spec in enumerate(data):
        body = _body(r, spec, k, materials, target)
        if target is None and isinstance(body, Plate):
            target = body
        bodies.append(body)
    return bodies


def _roles(bodies: list[Body]) -> tuple[str, ...]:
    """The last plate at rest is the wall, earlier ones layers, other bodies projectiles.

    A moving plate (a flyer) is a projectile.
    """
    plates = [k for k, b in enumerate(bodies) if isinstance(b, Plate) and b.velocity.speed == 0]
    return tuple("projectile" if k not in plates else "wall" if k == plates[-1] else "layer"
                 for k in range(len(bodies)))


def _cell_size(r: _Reader, data: Any, thinnest: float) -> float:
    """The target cell size [cm] from the [resolution] table and the thinnest wall [cm]."""
    res = r.table(data, "resolution", {"cells_through_thinnest", "cell_size", "curved_bodies"},
                  set())
    res = {k: v for k, v in res.items() if k != "curved_bodies"}
    if len(res) != 1:
        raise r.fail("resolution", "exactly one of 'cells_through_thinnest' or 'cell_size'",
                     sorted(res))
    if "cell_size" in res:
        return r.quantity(res["cell_size"], "resolution.cell_size", Dimension.LENGTH)
    cells = r.number(res["cells_through_thinnest"], "resolution.cells_through_thinnest",
                     1, 1000, integer=True)
    return thinnest / cells


def load_scene(path: str | Path, *, end_time: str | None = None,
               cells_through_thinnest: int | None = None,
               cell_size: str | None = None, density: str | None = None,
               viscosity_update: str | None = None, contact_surface: str | None = None,
               eos: list[str] | None = None) -> Scene:
    """Read and validate a scene file; local, no collectives.

    Args:
        path: The TOML file.
        end_time: Replaces ``scene.end_time`` (command-line override), validated the same way.
        cells_through_thinnest: Replaces the ``[resolution]`` table.
        cell_size: Replaces the ``[resolution]`` table by this cell size (a length, e.g.
            "2 mm"); not together with ``cells_through_thinnest``.
        density: Replaces ``numerics.density``, validated the same way.
        viscosity_update: Replaces ``numerics.viscosity_update``, validated the same way.
        contact_surface: Replaces ``numerics.contact_surface``, validated the same way.
        eos: ``"MATERIAL=KIND"`` items, each setting ``materials.MATERIAL.eos`` (a library
            material not in the file is added with itself as its base), validated the same way.

    Raises:
        SceneError: If the file is missing, not TOML, or holds a bad value.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError(str(path), "<file>", "an existing scene file", str(path)) from None
    except tomllib.TOMLDecodeError as err:
        raise SceneError(str(path), "<file>", "valid TOML", str(err)) from None
    if end_time is not None and isinstance(data.get("scene"), dict):
        data["scene"]["end_time"] = end_time
    if cells_through_thinnest is not None and cell_size is not None:
        raise SceneError(str(path), "resolution", "one override, not both",
                         [cells_through_thinnest, cell_size])
    res = data.get("resolution")
    keep = ({"curved_bodies": res["curved_bodies"]}
            if isinstance(res, dict) and "curved_bodies" in res else {})
    if cells_through_thinnest is not None:
        data["resolution"] = {"cells_through_thinnest": cells_through_thinnest, **keep}
    if cell_size is not None:
        data["resolution"] = {"cell_size": cell_size, **keep}
    for key, value in (("density", density), ("viscosity_update", viscosity_update),
                       ("contact_surface", contact_surface)):
        if value is not None:
            num = data.setdefault("numerics", {})
            if isinstance(num, dict):
                num[key] = value
    for item in eos or []:
        name, sep, kind = item.partition("=")
        if not (sep and name and kind):
            raise SceneError(str(path), "--eos", "MATERIAL=KIND, e.g. aluminium=tillotson", item)
        mats = data.setdefault("materials", {})
        if isinstance(mats, dict):
            spec = mats.setdefault(name, {"base": name})
            if isinstance(spec, dict):
                spec["eos"] = kind
    return parse_scene(data, str(path))
