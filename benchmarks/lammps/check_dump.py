"""Physical checks on LAMMPS dumps of the Piekutowski shot (written by make_input.py's input).

Usage: python check_dump.py DUMP [DUMP ...]        (needs numpy)

Per dump (lengths mm, velocities km/s; plate initially -2 <= z <= 0, sphere above it,
moving in -z; types 1, 2 = intact plate, sphere particles, 3, 4 = eroded ones):
 - hole: plate particles within the sphere radius of the shot axis that are still inside
   the plate's original thickness (-2 - l0/2 <= z <= l0/2), against the count at the start;
 - plate material thrown out behind the plate (z < -2 - 1 mm), all and within the radius;
 - debris-cloud front: the lowest z of all particles, and the 0.1 % quantile (robust front),
   with the mean vz of the 50 lowest particles; the sphere's and the plate's centre-of-mass vz;
 - counts of eroded (types 3, 4) and MACHDYN-deleted (mol < 0) particles, max speed.
"""

import sys

import numpy as np

R_SPHERE, PLATE_T, L0 = 9.53 / 2, 2.0, 0.4


def load(path):
    """A LAMMPS custom dump: (step, {column: values})."""
    with open(path) as f:
        lines = f.readlines()
    step, n = int(lines[1]), int(lines[3])
    cols = lines[8].split()[2:]
    a = np.loadtxt(lines[9:9 + n], ndmin=2)
    return step, {c: a[:, i] for i, c in enumerate(cols)}


def check(path):
    """Print the physical checks of one dump."""
    step, d = load(path)
    typ, x, y, z, vz = d["type"].astype(int), d["x"], d["y"], d["z"], d["vz"]
    plate, sphere = (typ == 1) | (typ == 3), (typ == 2) | (typ == 4)
    r = np.hypot(x, y)
    # plate nodes inside the sphere's radius at the start (x, y = (i + 1/2) l0, 6 layers)
    c = (np.arange(76) - 37.5) * L0
    n0 = int(np.sum(np.hypot(*np.meshgrid(c, c)) < R_SPHERE)) * 6
    in_plate = (z >= -PLATE_T - L0 / 2) & (z <= L0 / 2)
    behind = z < -PLATE_T - 1.0
    order = np.argsort(z)
    speed = np.sqrt(d["vx"] ** 2 + d["vy"] ** 2 + vz**2)
    print(f"{path}: step {step}")
    print(f"  hole: plate particles with r < {R_SPHERE} mm still in the plate's thickness: "
          f"{int(np.sum(plate & (r < R_SPHERE) & in_plate))} of {n0} at the start")
    print(f"  plate particles behind the plate (z < {-PLATE_T - 1.0} mm): {int(np.sum(plate & behind))}, "
          f"of them r < {R_SPHERE} mm: {int(np.sum(plate & behind & (r < R_SPHERE)))}")
    print(f"  front: z_min {z.min():.2f} mm, 0.1% quantile {np.quantile(z, 0.001):.2f} mm, "
          f"mean vz of the 50 lowest {vz[order[:50]].mean():.2f} km/s; max radius of particles "
          f"behind the plate {r[behind].max() if behind.any() else 0.0:.2f} mm")
    print(f"  centre-of-mass vz: sphere {vz[sphere].mean():.3f} km/s, plate {vz[plate].mean():.3f} km/s; "
          f"sphere particles behind the plate {int(np.sum(sphere & behind))} of {int(sphere.sum())}")
    print(f"  eroded {int(np.sum(typ >= 3))}, MACHDYN-deleted (mol < 0) {int(np.sum(d['mol'] < 0))}, "
          f"max speed {speed.max():.2f} km/s, particles faster than 6.7 km/s {int(np.sum(speed > 6.7))}")


if __name__ == "__main__":
    for p in sys.argv[1:]:
        check(p)
