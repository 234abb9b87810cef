"""Write the LAMMPS (MACHDYN / SMD, total-Lagrangian SPH) input for the Piekutowski shot.

Aluminium sphere, 9.53 mm diameter, 6.7 km/s, normal incidence on an aluminium plate
2.0 mm thick and 30 x 30 mm wide (at rest, free edges); run to --end-time after first contact.

Units (consistent set; LAMMPS is told `units si` as in the MACHDYN examples, but every number
below is in):  length mm, time us, mass mg  ->  velocity mm/us = km/s, density mg/mm^3 =
g/cm^3, pressure GPa, energy J, force kN.

Discretisation: both bodies on one simple cubic lattice of spacing l0 (--spacing), particles
on the lattice NODES. The plate's nodes span it edge to edge and face to face, centred on the
shot axis: 76 x 76 x 6 nodes at 0.4 mm (x, y = +-0.2 ... +-15.0, z = -2.0 ... 0.0). The sphere
takes the nodes of the same x-y lattice (so its particle columns are in line with the plate's)
inside its radius; its lowest layer starts a gap GAP_L0 * l0 above the plate's top face. Each
body's particle volume is its true volume divided by its particle count, so both masses are
exact. The count is computed here as LAMMPS's create_atoms does it and printed; the input makes
LAMMPS print its own counts too (run_lammps.sh compares them).

Choices that are not physical constants (l0 = lattice spacing):
 - kernel: `set diameter` 2.01 l0, i.e. each particle's kernel radius 1.005 l0 and a pair
   support r_i + r_j = 2.01 l0 (3 neighbour shells, 32 neighbours), as in the MACHDYN examples.
 - contact radius l0 (contact when centres of a sphere and a plate particle are < 2 l0 apart).
   With l0/2 (previous attempt) the contact could carry at most ~13 GPa (both layers
   interpenetrated before the springs stopped them) while a 6.7 km/s Al-on-Al impact needs
   ~90 GPa (rho0 Us up, up = 3.35 km/s): the sphere passed between the plate particles. With
   radius l0 and stiffness E/2 the contact between two flat sc layers reaches 90 GPa at a
   layer separation of ~0.33 mm (0.8 l0), so the bodies cannot interpenetrate.
 - contact stiffness E/2 (pair_coeff smd/hertz; its pair_style scale factor is 1.0, it scales
   the contact radii), as the smd/hertz docs advise ("roughly one half of Young's modulus").
 - contact only between the intact bodies (pair_coeff 1 2), not within one: smd/hertz
   self-contact treats pairs that start inside the kernel with half the contact distance,
   i.e. l0 with this radius, so any compression would add springs to the body's EOS.
 - artificial viscosity Q1 = 10 (linear) for the first T_VISC = 2 us after contact, then
   Q1 = 1; Q2 = 0; hourglass coefficient 10 (MACHDYN examples). MACHDYN caps the pair
   velocity in its viscosity at 0.01 x the signal speed (0.065 km/s), so Q1 = 1 does almost
   nothing in a 3 km/s shock: the rear face of the plate then rang up to 10 km/s (> impact
   speed). Q1 = 10 removed that; Q1 = 30 made the energy grow (+6 % in 0.17 us). A linear
   viscous pair force is explicit-stable only for dt below roughly 0.02 us / Q1 here: fine
   during the shock (steps ~1e-3 us) but not later, when steps reach ~0.01 us: with Q1 = 10
   throughout, the internal energy of the intact remnant of the sphere grew from 3 us on and
   the energy guard stopped the run at 4.2 us (+5 %). Hence the switch back to Q1 = 1.
 - initial gap between the bodies 2.25 l0 > kernel and contact range (2.01 and 2 l0).
 - Grueneisen sign: MACHDYN's ShockEOS returns the mean stress as -p_H + rho Gamma e
   (smd_material_models.cpp), i.e. the thermal term with the wrong sign (heated material is
   put in tension). Passing -Gamma0 gives the intended -(p_H + rho Gamma0 e).
 - fix smd/adjust_dt 0.1 (safety factor on the TLSPH CFL and Hertz contact steps).
 - fix smd/integrate_tlsph limit_velocity 2 x impact speed: a guard (c_speed_max shows it).
Failure and erosion. *FAILURE_MAX_PLASTIC_STRAIN 1.0 marks a particle damaged; MACHDYN then
lets its bonds soften and break in tension. Left like that every run blew up at 0.46-0.9 us
after contact (Q1 1 or 10, kernel 2.01 or 2.5 l0, with or without the failure card; 0.4 mm).
Each time one damaged particle with 7-20 of its ~31 bonds left jumped from ~100 GPa to
~1e5 GPa in one or two steps. The likely cause: its shape matrix, built from the remaining
(softened) bonds, is ill-conditioned (MACHDYN's pseudo-inverse has no conditioning limit),
so det F goes wild, and the shock EOS is singular at V/V0 = 1 - 1/s = 0.29, inside
MACHDYN's allowed det F range 0.2..2.
So the input runs in chunks of CHUNK steps and, after each, ERODES every intact particle that
is damaged, has lost half of the bonds it had at first contact, or was deleted by MACHDYN:
it leaves TLSPH (types 1, 2 -> 3, 4, a molecule of its own) and goes on as a free mass
point with Hertz contact (radius ERODED_CONTACT_RADIUS l0) with the other body and with other
eroded particles, not with the intact part of its own body (its former neighbours would
start deep inside its contact range). With radius l0 for eroded particles the energy rose
4.6 % in a 0.8 mm test (springs between compressed former neighbours appear charged); with
l0/2 it falls instead (by the contact energy the erosion drops: -4.1 % at 0.4 mm, all of it
in the first 1.8 us). Eroded particles make up the debris cloud.
MACHDYN itself zeroes the velocity of a particle it deletes (det F outside 0.2..2, or no
bonds); the input gives such a particle back its velocity of the step before (fix
store/state + fix smd/setvel on the newly deleted), and the next chunk erodes it.
Each chunk starts with a force evaluation, in which MACHDYN also advances the deviatoric
stress and plastic strain by one increment (1 extra per CHUNK steps).

Usage: python make_input.py [--spacing 0.4] [--end-time 8] [-o in.piekutowski]
"""

import argparse
import math

# --- material: aluminium, project values (report Appendix B; s, Gamma0 from Steinberg) ---
RHO = 2.7  # density [g/cm^3 = mg/mm^3]
K = 78.32  # bulk modulus [GPa]
G = 27.1  # shear modulus [GPa]
E = 9 * K * G / (3 * K + G)  # Young's modulus [GPa], 72.9
NU = (3 * K - 2 * G) / (2 * (3 * K + G))  # Poisson ratio [-], 0.345
C0 = math.sqrt(K / RHO)  # bulk sound speed [mm/us], 5.386
S_HUG = 1.40  # Hugoniot slope Us = c0 + s up [-]
GAMMA0 = 1.97  # Grueneisen Gamma0 [-]
GAMMA_ARG = -GAMMA0  # passed to *EOS_SHOCK: sign fix, see above
# Johnson-Cook flow stress Y = A + B eps_p^n; no rate (C = 0); MACHDYN has the thermal
# factor commented out in its source, so T0, Tmelt, m and cp below do not enter.
JC_A = 0.290  # [GPa]
JC_N = 0.1  # hardening exponent [-] (the project's Steinberg exponent)
JC_B = (0.580 - JC_A) / 0.3**JC_N  # [GPa], 0.327: Y = 0.580 GPa at eps_p = 0.3
JC_C, JC_EPSDOT0, JC_T0, JC_TMELT, JC_M = 0.0, 1.0, 293.0, 933.0, 1.0  # [-, 1/us, K, K, -]
CP = 0.897e-3  # heat capacity [J/(mg K)] (unused, see above)
EPS_FAIL = 1.0  # failure at effective plastic strain 1.0
Q1, Q2, HG = 10.0, 0.0, 10.0  # artificial viscosity (linear, quadratic), hourglass coefficient
Q1_LATE, T_VISC = 1.0, 2.0  # Q1 from T_VISC us after contact on (see above)

# --- geometry [mm] and impact speed [mm/us] ---
R_SPHERE = 9.53 / 2
PLATE_W, PLATE_T = 30.0, 2.0  # plate spans |x|, |y| <= W/2 and -T <= z <= 0
V_IMPACT = 6.7
V_LIMIT = 2 * V_IMPACT  # limit_velocity guard [mm/us]

# --- discretisation, in units of l0 (see the list above) ---
KERNEL_DIAMETER = 2.01  # `set diameter`
CONTACT_RADIUS = 1.0  # `set smd/contact/radius`
HERTZ_STIFFNESS = E / 2  # [GPa]
GAP_L0 = 2.25  # initial gap between the plate's top and the sphere's lowest layer
ERODED_CONTACT_RADIUS = 0.5  # `set smd/contact/radius` of eroded particles
CHUNK = 20  # steps per run chunk (erosion check after each)
ERODE_FRACTION = 0.5  # erode a particle once it has fewer bonds than this x its bonds at contact


def frac(a):
    """The fractional part of a, rounded to 1e-9 (a lattice origin in units of l0)."""
    return round(a - math.floor(a), 9) % 1.0


def nodes(n, centre, l0):
    """N lattice nodes, spacing l0, centred on `centre`; returns (coords, lattice origin)."""
    c = [centre + (i - (n - 1) / 2) * l0 for i in range(n)]
    return c, frac(c[0] / l0)


def lattice_axis(lo, hi, origin, l0):
    """Coordinates (i + origin) * l0 inside [lo, hi], computed as LAMMPS's lattice does."""
    i0, i1 = math.floor(lo / l0) - 1, math.ceil(hi / l0) + 1
    return [c for c in ((i + origin) * l0 for i in range(i0, i1 + 1)) if lo <= c <= hi]


def geometry(l0):
    """Lattice origins, region bounds and particle counts; all lengths in mm."""
    eps = 1e-6
    nx, nz = math.floor(PLATE_W / l0 + eps) + 1, math.floor(PLATE_T / l0 + eps) + 1
    px, ox = nodes(nx, 0.0, l0)
    pz, oz = nodes(nz, -PLATE_T / 2, l0)
    half_x, z_lo, z_top = px[-1] + l0 / 4, pz[0] - l0 / 4, pz[-1]  # region bounds with margin
    n_plate = len(lattice_axis(-half_x, half_x, ox, l0)) ** 2 * len(lattice_axis(z_lo, z_top + l0 / 4, oz, l0))
    # sphere: nodes (i + ox) l0 about its own centre (0, 0, zc)
    k = math.ceil(R_SPHERE / l0) + 1
    offs = [(i + ox) * l0 for i in range(-k, k + 1)]
    z_low = min(z for x in offs for y in offs for z in offs if x * x + y * y + z * z <= R_SPHERE**2)
    zc = round(z_top + GAP_L0 * l0 - z_low, 9)
    osz = frac(zc / l0 + ox)  # lattice origin that puts nodes at zc + (k + ox) l0
    sx = lattice_axis(-R_SPHERE, R_SPHERE, ox, l0)
    sz = lattice_axis(zc - R_SPHERE, zc + R_SPHERE, osz, l0)
    n_sphere = sum(1 for x in sx for y in sx for z in sz if x * x + y * y + (z - zc) ** 2 <= R_SPHERE**2)
    return dict(n_plate=n_plate, n_sphere=n_sphere, nx=nx, nz=nz, ox=ox, oz=oz, osz=osz,
                half_x=half_x, z_lo=z_lo, z_hi=z_top + l0 / 4, z_top=z_top, zc=zc)


def tlsph_coeff(t, q1):
    """The smd/tlsph pair_coeff card of atom type t with linear viscosity q1."""
    return f"""pair_coeff      {t} {t} smd/tlsph *COMMON {RHO!r} {E!r} {NU!r} {q1!r} {Q2!r} {HG!r} {CP!r} &
                *EOS_SHOCK {C0!r} {S_HUG!r} {GAMMA_ARG!r} &
                *JOHNSON_COOK {JC_A!r} {JC_B!r} {JC_N!r} {JC_C!r} {JC_EPSDOT0!r} {JC_T0!r} {JC_TMELT!r} {JC_M!r} &
                *FAILURE_MAX_PLASTIC_STRAIN {EPS_FAIL!r} &
                *END"""


def chunk_loop(name, t_stop, l0):
    """Chunks of CHUNK steps up to t_stop [us after contact], eroding and dumping between."""
    return f"""fix             stop all halt 1 v_t_imp >= {t_stop!r} error continue
variable        pre string yes                              # full set-up for the first chunk only
label           {name}
run             {CHUNK} pre ${{pre}} post no
variable        pre string no
group           erode variable erode
variable        n_eroded equal $(v_n_eroded+count(erode))
set             group erode mol v_mol_alone
set             group erode type v_type_eroded
set             group erode smd/contact/radius {ERODED_CONTACT_RADIUS * l0!r}
group           erode delete
if              "$(v_t_imp) >= ${{t_dump}}" then &
                "write_dump all custom dump.$(v_t_imp:%.2f)us id type mol x y z vx vy vz c_epl c_dam c_eint modify sort id" &
                "print 'DUMP t_impact $(v_t_imp:%.4f) us step $(step) energy $(v_e_tot:%.1f) J eroded ${{n_eroded}}'" &
                "variable t_dump equal $(floor(v_t_imp)+1.0)"
if              "$(v_t_imp) < {t_stop!r} && $(v_guard) < 0.5" then "jump SELF {name}"
unfix           stop"""


def lammps_input(l0, end_time, g):
    """The LAMMPS input for spacing l0 [mm], end_time [us] after contact, geometry g."""
    v_sphere = 4.0 / 3.0 * math.pi * R_SPHERE**3 / g["n_sphere"]  # [mm^3]
    v_plate = PLATE_W**2 * PLATE_T / g["n_plate"]  # [mm^3]
    h, cr = KERNEL_DIAMETER * l0, CONTACT_RADIUS * l0
    hx, zc, R = g["half_x"], g["zc"], R_SPHERE
    e_impact = 0.5 * RHO * v_sphere * g["n_sphere"] * V_IMPACT**2  # [J]
    m = 2 * l0  # box margin [mm]; the box shrink-wraps (boundary sm) from the first step
    return f"""\
# Piekutowski debris-cloud shot, MACHDYN total-Lagrangian SPH; written by make_input.py
# units: mm, us, mg -> km/s, g/cm^3, GPa, J (LAMMPS `units si` label only)
# spacing l0 = {l0} mm; particles (on lattice nodes): sphere {g['n_sphere']}, plate {g['n_plate']} ({g['nx']}x{g['nx']}x{g['nz']}), total {g['n_sphere'] + g['n_plate']}
dimension       3
units           si
boundary        sm sm sm
atom_style      smd
atom_modify     map array
comm_modify     vel yes
newton          off
neigh_modify    every 1 delay 0 check yes
neighbor        {h!r} bin                 # skin = kernel diameter [mm]

region          box block {-hx - m!r} {hx + m!r} {-hx - m!r} {hx + m!r} {g['z_lo'] - m!r} {zc + R + m!r} units box
create_box      4 box                         # types 3, 4: eroded plate, sphere particles
# plate (type 1, mol 2): nodes edge to edge, top layer at z = {g['z_top']!r} mm
lattice         sc {l0!r} origin {g['ox']!r} {g['ox']!r} {g['oz']!r}
region          plate block {-hx!r} {hx!r} {-hx!r} {hx!r} {g['z_lo']!r} {g['z_hi']!r} units box
create_atoms    1 region plate
# sphere (type 2, mol 1): same x-y nodes, z nodes shifted to zc + (k + {g['ox']!r}) l0
lattice         sc {l0!r} origin {g['ox']!r} {g['ox']!r} {g['osz']!r}
region          sphere sphere 0.0 0.0 {zc!r} {R!r} units box
create_atoms    2 region sphere
group           plate type 1
group           sphere type 2
group           tlsph union plate sphere     # pair smd/tlsph needs a group of this name
set             group sphere mol 1
set             group plate mol 2
print           "PARTICLES sphere $(count(sphere)) plate $(count(plate)) total $(count(all))"

set             group plate volume {v_plate!r}       # [mm^3]
set             group sphere volume {v_sphere!r}     # [mm^3]
set             group all smd/mass/density {RHO!r}   # mass = volume * density [mg]
set             group all diameter {h!r}             # kernel radius {h / 2!r} mm per particle
set             group all smd/contact/radius {cr!r}  # [mm]
velocity        sphere set 0.0 0.0 {-V_IMPACT!r} sum no units box   # [km/s]

# aluminium: E [GPa], nu, Q1, Q2, hourglass, cp; shock EOS (c0 [km/s], s, -Gamma0: sign fix,
# see make_input.py); Johnson-Cook (A, B [GPa], n, C, epsdot0 [1/us], T0, Tmelt [K], m);
# failure at effective plastic strain {EPS_FAIL}
pair_style      hybrid/overlay smd/tlsph smd/hertz 1.0
{tlsph_coeff(1, Q1)}
{tlsph_coeff(2, Q1)}
# Hertz contact, stiffness E/2 [GPa]: between the bodies, and between eroded particles
# (types 3, 4) and everything but the intact particles of their own body
pair_coeff      1 2 smd/hertz {HERTZ_STIFFNESS!r}
pair_coeff      1 4 smd/hertz {HERTZ_STIFFNESS!r}
pair_coeff      2 3 smd/hertz {HERTZ_STIFFNESS!r}
pair_coeff      3* 4 smd/hertz {HERTZ_STIFFNESS!r}
pair_coeff      3 3 smd/hertz {HERTZ_STIFFNESS!r}
pair_coeff      1 3 none
pair_coeff      2 4 none

variable        is_deleted atom mol<0
fix             dtfix all smd/adjust_dt 0.1
# MACHDYN zeroes the velocity of a particle it deletes (det F out of 0.2..2 or no bonds left);
# give it back its velocity of the step before (then it moves on under contact forces only)
# (the *_now fixes are defined twice so that each *_prev fix copies before its *_now updates)
fix             v_now all store/state 1 vx vy vz
fix             del_now all store/state 1 v_is_deleted
fix             v_prev all store/state 1 f_v_now[1] f_v_now[2] f_v_now[3]
fix             del_prev all store/state 1 f_del_now
unfix           v_now
unfix           del_now
fix             v_now all store/state 1 vx vy vz
fix             del_now all store/state 1 v_is_deleted
variable        newly_deleted atom (mol<0)&&(f_del_prev<0.5)
variable        vx_prev atom f_v_prev[1]
variable        vy_prev atom f_v_prev[2]
variable        vz_prev atom f_v_prev[3]
group           newly_deleted dynamic all var newly_deleted every 1
fix             restore newly_deleted smd/setvel v_vx_prev v_vy_prev v_vz_prev
fix             integration all smd/integrate_tlsph limit_velocity {V_LIMIT!r}

compute         eint all smd/internal/energy
compute         eint_sum all reduce sum c_eint
compute         ke_atom all ke/atom
compute         ke_sum all reduce sum c_ke_atom
compute         dam all smd/damage
compute         epl all smd/plastic/strain
compute         nn all smd/tlsph/num/neighs              # intact bonds per particle
compute         nn_min all reduce min c_nn
compute         n_damaged all reduce sum c_dam
variable        speed atom sqrt(vx*vx+vy*vy+vz*vz)
compute         speed_max all reduce max v_speed
compute         n_deleted all reduce sum v_is_deleted
variable        t equal f_dtfix                              # time since start [us]
variable        t_contact equal 0.0
variable        t_imp equal v_t-v_t_contact                  # time since first contact [us]
variable        e_tot equal c_ke_sum+c_eint_sum+pe           # [J]
variable        e_impact equal {e_impact!r}             # 0.5 m v^2 of the sphere [J]
variable        z_min equal bound(all,zmin)                  # lowest particle [mm]
variable        vz_sphere equal vcm(sphere,z)                # [km/s]
variable        vz_plate equal vcm(plate,z)                  # [km/s]
thermo_style    custom step dt v_t_imp c_ke_sum c_eint_sum pe v_e_tot c_speed_max &
                v_vz_sphere v_vz_plate v_z_min c_n_damaged c_n_deleted c_nn_min
thermo_modify   flush yes
thermo          20

# stage 1: up to the first step with contact energy (first contact)
variable        touch equal pe>0.0
fix             contact all halt 1 v_touch > 0.5 error continue
run             100000
unfix           contact
variable        t_contact equal $(v_t)
print           "FIRST_CONTACT step $(step) t $(v_t:%.6f) us dt $(dt:%.4e) us"

# stage 2: to t_end = {end_time!r} us after first contact, in chunks of {CHUNK} steps. After each
# chunk, intact particles that are damaged (plastic strain >= {EPS_FAIL}), have lost half of the
# bonds they had at first contact, or were deleted by MACHDYN are eroded: type +2, a molecule
# of their own, contact radius {ERODED_CONTACT_RADIUS * l0!r} mm; from then on they are free mass points
# with Hertz contact (see make_input.py). A dump is written after the first chunk past each
# whole us. Blow-up guard: stop if the total energy rises 5 % above the impact energy or the
# summed internal energy goes negative.
fix             nn0 all store/state 0 c_nn                  # bonds per particle at first contact
variable        erode atom (type<=2)&&((mol<0)||(c_dam>0.5)||(c_nn<{ERODE_FRACTION!r}*f_nn0))
variable        mol_alone atom 1000000+id                    # a molecule of its own: no bonds
variable        type_eroded atom type+2
variable        guard equal (v_e_tot>1.05*v_e_impact)||(c_eint_sum<0.0)
fix             guard all halt 1 v_guard > 0.5 error continue
variable        n_eroded equal 0
variable        t_dump equal 1.0
{chunk_loop("shock", min(T_VISC, end_time), l0)}
if              "$(v_guard) > 0.5 || $(v_t_imp) >= {end_time!r}" then "jump SELF finish"
# after the shock: back to Q1 = {Q1_LATE} (Q1 = {Q1} destabilises the steps of ~0.01 us that follow)
{tlsph_coeff(1, Q1_LATE)}
{tlsph_coeff(2, Q1_LATE)}
{chunk_loop("late", end_time, l0)}
label           finish
print           "END step $(step) t_impact $(v_t_imp:%.6f) us energy $(v_e_tot:%.3f) J of $(v_e_impact:%.3f) J eroded ${{n_eroded}} guard $(v_guard)"
write_dump      all custom final.dump id type mol x y z vx vy vz c_epl c_dam c_eint modify sort id
"""


def main():
    """Write the input (or print the particle counts) for the command-line arguments."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spacing", type=float, default=0.4, help="lattice spacing l0 [mm]")
    ap.add_argument("--end-time", type=float, default=8.0, help="end time after first contact [us]")
    ap.add_argument("-o", "--output", default="in.piekutowski", help="input file to write")
    ap.add_argument("--count-only", action="store_true",
                    help="print the total particle count and write nothing")
    a = ap.parse_args()
    g = geometry(a.spacing)
    if a.count_only:
        print(g["n_sphere"] + g["n_plate"])
        return
    with open(a.output, "w") as f:
        f.write(lammps_input(a.spacing, a.end_time, g))
    print(f"particles: sphere {g['n_sphere']} plate {g['n_plate']} "
          f"({g['nx']}x{g['nx']}x{g['nz']}) total {g['n_sphere'] + g['n_plate']}")


if __name__ == "__main__":
    main()
