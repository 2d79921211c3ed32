//! The armor's outer shell: a convex solid described by its surfaces.
//!
//! The paper (eq. 6) describes the shell by surfaces `f_k(P) = 0`. Here every
//! surface is the boundary of a convex region `f_k(P) <= 0` and the shell is
//! the intersection of those regions, so any convex shell can be built from
//! planes (boxes, general polyhedra), spheres (domes) and cylinders (rounded
//! sides). `f_k` is a true signed distance for planes and spheres and for
//! cylinders, which keeps the nearest-point search and the uncertainty
//! linearisation well conditioned.
//!
//! All coordinates are in the armor frame, metres.

use crate::math::Vec3;

/// Below this the direction of a line counts as parallel to a plane or to a
/// cylinder's axis.
const PARALLEL_EPS: f64 = 1e-12;

/// One convex region bounding the shell.
#[derive(Debug, Clone, PartialEq)]
pub enum SurfaceShape {
    /// The half-space `normal . P <= offset`; `normal` is the unit outward normal.
    Plane { normal: Vec3, offset: f64 },
    /// The ball `|P - center| <= radius`.
    Sphere { center: Vec3, radius: f64 },
    /// The infinite cylinder of points within `radius` of the line through
    /// `point` along the unit vector `axis`. Cap it with planes.
    Cylinder {
        point: Vec3,
        axis: Vec3,
        radius: f64,
    },
}

/// A named surface of the shell.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    pub name: String,
    pub shape: SurfaceShape,
    /// Whether a person can touch it; contacts located on other surfaces are
    /// flagged.
    pub touchable: bool,
}

impl Surface {
    /// `f_k(P)`: negative inside, zero on the surface, positive outside,
    /// in metres.
    pub fn signed_distance(&self, p: &Vec3) -> f64 {
        match &self.shape {
            SurfaceShape::Plane { normal, offset } => normal.dot(p) - offset,
            SurfaceShape::Sphere { center, radius } => (p - center).norm() - radius,
            SurfaceShape::Cylinder {
                point,
                axis,
                radius,
            } => {
                let r = p - point;
                (r - axis * axis.dot(&r)).norm() - radius
            }
        }
    }

    /// Unit outward normal of the surface at (or nearest to) `p`.
    pub fn outward_normal(&self, p: &Vec3) -> Vec3 {
        match &self.shape {
            SurfaceShape::Plane { normal, .. } => *normal,
            SurfaceShape::Sphere { center, .. } => {
                let r = p - center;
                let n = r.norm();
                // At the very centre any direction is as good as another.
                if n > 0.0 { r / n } else { Vec3::z() }
            }
            SurfaceShape::Cylinder { point, axis, .. } => {
                let r = p - point;
                let radial = r - axis * axis.dot(&r);
                let n = radial.norm();
                if n > 0.0 {
                    radial / n
                } else {
                    any_perpendicular(axis)
                }
            }
        }
    }

    /// The interval of `s` for which `origin + s * dir` is inside this
    /// region, or `None` if the line never is. Bounds may be infinite.
    pub fn line_interval(&self, origin: &Vec3, dir: &Vec3) -> Option<(f64, f64)> {
        match &self.shape {
            SurfaceShape::Plane { normal, offset } => {
                let nd = normal.dot(dir);
                let gap = offset - normal.dot(origin);
                if nd.abs() < PARALLEL_EPS {
                    // Parallel to the plane: everywhere inside or nowhere.
                    (gap >= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY))
                } else if nd > 0.0 {
                    Some((f64::NEG_INFINITY, gap / nd))
                } else {
                    Some((gap / nd, f64::INFINITY))
                }
            }
            SurfaceShape::Sphere { center, radius } => {
                quadratic_interval(dir.norm_squared(), origin - center, *dir, *radius)
            }
            SurfaceShape::Cylinder {
                point,
                axis,
                radius,
            } => {
                let r = origin - point;
                let r_perp = r - axis * axis.dot(&r);
                let d_perp = dir - axis * axis.dot(dir);
                let a = d_perp.norm_squared();
                if a < PARALLEL_EPS {
                    (r_perp.norm() <= *radius).then_some((f64::NEG_INFINITY, f64::INFINITY))
                } else {
                    quadratic_interval(a, r_perp, d_perp, *radius)
                }
            }
        }
    }
}

/// Solves `|r + s d|^2 <= radius^2` for `s`, where `a = |d|^2 > 0`.
fn quadratic_interval(a: f64, r: Vec3, d: Vec3, radius: f64) -> Option<(f64, f64)> {
    let b = r.dot(&d);
    let c = r.norm_squared() - radius * radius;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    Some(((-b - root) / a, (-b + root) / a))
}

/// Some unit vector perpendicular to the unit vector `v`.
pub fn any_perpendicular(v: &Vec3) -> Vec3 {
    let helper = if v.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    v.cross(&helper).normalize()
}

/// Where a line meets the shell, if it does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineHit {
    /// Line parameter where the line enters the shell going along `dir`.
    pub enter_s: f64,
    /// Index of the surface it enters through.
    pub enter_surface: usize,
    /// Line parameter where it leaves.
    pub exit_s: f64,
    /// Index of the surface it leaves through.
    pub exit_surface: usize,
}

/// A convex shell: the intersection of its surfaces' regions.
#[derive(Debug, Clone, PartialEq)]
pub struct Shell {
    surfaces: Vec<Surface>,
    /// A point strictly inside, used to bracket searches.
    interior: Vec3,
    /// Radius around `interior` that contains the whole shell.
    bounding_radius: f64,
}

/// Why a list of surfaces is not a usable shell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShellError {
    #[error("the shell has no surfaces")]
    Empty,
    #[error("surface `{name}`: {reason}")]
    BadSurface { name: String, reason: String },
    #[error(
        "the point {point:?} must be strictly inside the shell, but is outside surface `{surface}`"
    )]
    InteriorOutside { point: [f64; 3], surface: String },
    #[error("the shell is unbounded along direction {direction:?}: add surfaces to close it")]
    Unbounded { direction: [f64; 3] },
}

impl Shell {
    /// Builds a shell and checks it: every surface well formed, `interior`
    /// strictly inside, and the solid closed in every direction.
    pub fn new(surfaces: Vec<Surface>, interior: Vec3) -> Result<Shell, ShellError> {
        if surfaces.is_empty() {
            return Err(ShellError::Empty);
        }
        for s in &surfaces {
            let bad = |reason: &str| ShellError::BadSurface {
                name: s.name.clone(),
                reason: reason.to_owned(),
            };
            match &s.shape {
                SurfaceShape::Plane { normal, offset } => {
                    if !is_unit(normal) || !offset.is_finite() {
                        return Err(bad("a plane needs a finite offset and a unit normal"));
                    }
                }
                SurfaceShape::Sphere { center, radius } => {
                    if !(is_finite(center) && radius.is_finite() && *radius > 0.0) {
                        return Err(bad("a sphere needs a finite centre and a positive radius"));
                    }
                }
                SurfaceShape::Cylinder {
                    point,
                    axis,
                    radius,
                } => {
                    if !(is_finite(point) && is_unit(axis) && radius.is_finite() && *radius > 0.0) {
                        return Err(bad(
                            "a cylinder needs a finite point, a unit axis and a positive radius",
                        ));
                    }
                }
            }
            if s.signed_distance(&interior) >= 0.0 {
                return Err(ShellError::InteriorOutside {
                    point: interior.into(),
                    surface: s.name.clone(),
                });
            }
        }
        let mut shell = Shell {
            surfaces,
            interior,
            bounding_radius: 0.0,
        };
        // Close the solid in 26 directions (faces, edges and corners of a cube
        // of directions); the farthest exit bounds the shell for our searches.
        let mut radius: f64 = 0.0;
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    if (i, j, k) == (0, 0, 0) {
                        continue;
                    }
                    let dir = Vec3::new(i as f64, j as f64, k as f64).normalize();
                    let hit = shell.clip_line(&interior, &dir);
                    match hit {
                        Some(h) if h.exit_s.is_finite() && h.enter_s.is_finite() => {
                            radius = radius.max(h.exit_s).max(-h.enter_s);
                        }
                        _ => {
                            return Err(ShellError::Unbounded {
                                direction: dir.into(),
                            });
                        }
                    }
                }
            }
        }
        shell.bounding_radius = radius * 2.0;
        Ok(shell)
    }

    /// An axis-aligned box with the six faces named `right` (+x), `left`
    /// (-x), `back` (+y), `front` (-y), `top` (+z) and `bottom` (-z).
    pub fn cuboid(min: Vec3, max: Vec3) -> Result<Shell, ShellError> {
        Shell::new(box_surfaces(min, max), (min + max) / 2.0)
    }

    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// Index of the surface with this name.
    pub fn surface_index(&self, name: &str) -> Option<usize> {
        self.surfaces.iter().position(|s| s.name == name)
    }

    /// A point strictly inside the shell.
    pub fn interior(&self) -> Vec3 {
        self.interior
    }

    /// `max_k f_k(P)`: the signed distance to the shell for points outside
    /// (exact for a single violated surface), negative inside.
    pub fn signed_distance(&self, p: &Vec3) -> (f64, usize) {
        let mut best = (f64::NEG_INFINITY, 0);
        for (k, s) in self.surfaces.iter().enumerate() {
            let d = s.signed_distance(p);
            if d > best.0 {
                best = (d, k);
            }
        }
        best
    }

    /// Intersects the line `origin + s * dir` with the shell. `None` when the
    /// line misses it.
    pub fn clip_line(&self, origin: &Vec3, dir: &Vec3) -> Option<LineHit> {
        let mut hit = LineHit {
            enter_s: f64::NEG_INFINITY,
            enter_surface: 0,
            exit_s: f64::INFINITY,
            exit_surface: 0,
        };
        for (k, s) in self.surfaces.iter().enumerate() {
            let (lo, hi) = s.line_interval(origin, dir)?;
            if lo > hit.enter_s {
                hit.enter_s = lo;
                hit.enter_surface = k;
            }
            if hi < hit.exit_s {
                hit.exit_s = hi;
                hit.exit_surface = k;
            }
        }
        (hit.enter_s <= hit.exit_s).then_some(hit)
    }

    /// For a line that misses the shell: the line parameter of its closest
    /// approach (minimising `max_k f_k`, a convex function of `s`) and the
    /// point of the shell surface nearest to it, with that point's surface
    /// and the miss distance in metres.
    pub fn nearest_to_line(&self, origin: &Vec3, dir: &Vec3) -> (Vec3, usize, f64) {
        let dir = dir.normalize();
        let s_mid = (self.interior - origin).dot(&dir);
        let (mut lo, mut hi) = (s_mid - self.bounding_radius, s_mid + self.bounding_radius);
        let g = |s: f64| self.signed_distance(&(origin + dir * s)).0;
        // Golden-section search: 60 steps shrink the bracket by 1e-12.
        const INV_PHI: f64 = 0.618_033_988_749_894_8;
        let mut a = hi - INV_PHI * (hi - lo);
        let mut b = lo + INV_PHI * (hi - lo);
        let (mut ga, mut gb) = (g(a), g(b));
        for _ in 0..60 {
            if ga < gb {
                hi = b;
                b = a;
                gb = ga;
                a = hi - INV_PHI * (hi - lo);
                ga = g(a);
            } else {
                lo = a;
                a = b;
                ga = gb;
                b = lo + INV_PHI * (hi - lo);
                gb = g(b);
            }
        }
        let q = origin + dir * ((lo + hi) / 2.0);
        let (miss, _) = self.signed_distance(&q);
        let (p, k) = self.project_to_surface(q);
        (p, k, miss.max(0.0))
    }

    /// Moves a point onto the shell's surface by repeated projection onto the
    /// most violated surface (alternating projections converge for convex
    /// sets); a point inside is pushed out through its nearest surface.
    pub fn project_to_surface(&self, mut p: Vec3) -> (Vec3, usize) {
        for _ in 0..16 {
            let (d, k) = self.signed_distance(&p);
            if d.abs() < 1e-12 {
                return (p, k);
            }
            if d < 0.0 {
                // Inside: the nearest surface is the one with the largest
                // (least negative) distance, which is `k`.
                let n = self.surfaces[k].outward_normal(&p);
                return (p - n * d, k);
            }
            let n = self.surfaces[k].outward_normal(&p);
            p -= n * d;
        }
        let (_, k) = self.signed_distance(&p);
        (p, k)
    }
}

/// A triangle mesh of a shell's surface, for viewers (the gateway's
/// Foxglove scene): vertices on the surface, triangles counter-clockwise
/// seen from outside.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// The volume the mesh encloses (divergence theorem), m^3: positive when
    /// its triangles face outwards.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }
}

impl Shell {
    /// The surface as a mesh of `12 n^2` triangles: an `n` x `n` grid on
    /// each face of the box that the shell's extents along the axes (from
    /// its interior point) span, each grid point carried onto the shell
    /// along its ray from the interior point (the shell is convex, so every
    /// ray leaves it once). A box shell's mesh is exact, edges included; a
    /// curved one's is as fine as the grid. `n` is clamped to 1..=64.
    pub fn mesh(&self, n: usize) -> Mesh {
        let n = n.clamp(1, 64);
        let o = self.interior;
        // How far the shell reaches from `o` along -x, +x, -y, +y, -z, +z.
        let reach = |axis: usize, sign: f64| {
            let mut dir = Vec3::zeros();
            dir[axis] = sign;
            self.clip_line(&o, &dir).map_or(0.0, |h| h.exit_s)
        };
        let lo = Vec3::new(-reach(0, -1.0), -reach(1, -1.0), -reach(2, -1.0));
        let hi = Vec3::new(reach(0, 1.0), reach(1, 1.0), reach(2, 1.0));
        let mut mesh = Mesh {
            vertices: Vec::with_capacity(6 * (n + 1) * (n + 1)),
            triangles: Vec::with_capacity(12 * n * n),
        };
        for axis in 0..3 {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            for outward in [false, true] {
                let base = mesh.vertices.len() as u32;
                for i in 0..=n {
                    for j in 0..=n {
                        let mut q = Vec3::zeros();
                        q[axis] = if outward { hi[axis] } else { lo[axis] };
                        q[b] = lo[b] + (hi[b] - lo[b]) * i as f64 / n as f64;
                        q[c] = lo[c] + (hi[c] - lo[c]) * j as f64 / n as f64;
                        let exit = self.clip_line(&o, &q).map_or(1.0, |h| h.exit_s);
                        mesh.vertices.push(o + q * exit);
                    }
                }
                let at = |i: usize, j: usize| base + (i * (n + 1) + j) as u32;
                for i in 0..n {
                    for j in 0..n {
                        // e_b x e_c = e_axis: (i, j) -> (i+1, j) -> (i+1, j+1)
                        // turns counter-clockwise seen from +axis.
                        let (p, q, r, s) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                        if outward {
                            mesh.triangles.push([p, q, r]);
                            mesh.triangles.push([p, r, s]);
                        } else {
                            mesh.triangles.push([p, r, q]);
                            mesh.triangles.push([p, s, r]);
                        }
                    }
                }
            }
        }
        mesh
    }
}

/// The six faces of an axis-aligned box, as planes.
pub fn box_surfaces(min: Vec3, max: Vec3) -> Vec<Surface> {
    let face = |name: &str, normal: Vec3, offset: f64| Surface {
        name: name.to_owned(),
        shape: SurfaceShape::Plane { normal, offset },
        touchable: true,
    };
    vec![
        face("right", Vec3::x(), max.x),
        face("left", -Vec3::x(), -min.x),
        face("back", Vec3::y(), max.y),
        face("front", -Vec3::y(), -min.y),
        face("top", Vec3::z(), max.z),
        face("bottom", -Vec3::z(), -min.z),
    ]
}

fn is_finite(v: &Vec3) -> bool {
    v.iter().all(|c| c.is_finite())
}

fn is_unit(v: &Vec3) -> bool {
    is_finite(v) && (v.norm() - 1.0).abs() < 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn paper_box() -> Shell {
        Shell::cuboid(Vec3::new(-0.1, -0.0505, 0.0), Vec3::new(0.1, 0.0505, 0.107)).unwrap()
    }

    /// A box with a spherical dome on top and rounded (cylindrical) ends.
    fn curved_shell() -> Shell {
        let mut s = box_surfaces(Vec3::new(-0.1, -0.05, 0.0), Vec3::new(0.1, 0.05, 0.12));
        s.push(Surface {
            name: "dome".into(),
            shape: SurfaceShape::Sphere {
                center: Vec3::new(0.0, 0.0, -0.05),
                radius: 0.16,
            },
            touchable: true,
        });
        s.push(Surface {
            name: "barrel".into(),
            shape: SurfaceShape::Cylinder {
                point: Vec3::new(0.0, 0.0, 0.0),
                axis: Vec3::y(),
                radius: 0.13,
            },
            touchable: true,
        });
        Shell::new(s, Vec3::new(0.0, 0.0, 0.05)).unwrap()
    }

    #[test]
    fn a_vertical_line_through_the_box_enters_at_the_top_going_down() {
        let shell = paper_box();
        let hit = shell
            .clip_line(&Vec3::new(0.02, 0.01, 0.5), &-Vec3::z())
            .unwrap();
        let top = shell.surface_index("top").unwrap();
        assert_eq!(hit.enter_surface, top);
        assert!((hit.enter_s - (0.5 - 0.107)).abs() < 1e-12);
        assert_eq!(hit.exit_surface, shell.surface_index("bottom").unwrap());
        // The same line pushed upwards enters through the underside.
        let up = shell
            .clip_line(&Vec3::new(0.02, 0.01, 0.5), &Vec3::z())
            .unwrap();
        assert_eq!(up.enter_surface, shell.surface_index("bottom").unwrap());
    }

    #[test]
    fn a_line_beside_the_box_misses_and_the_nearest_point_is_on_the_face() {
        let shell = paper_box();
        // Parallel to z, 3 mm beyond the right face.
        let origin = Vec3::new(0.103, 0.0, 0.05);
        assert!(shell.clip_line(&origin, &-Vec3::z()).is_none());
        let (p, k, miss) = shell.nearest_to_line(&origin, &-Vec3::z());
        assert_eq!(shell.surfaces()[k].name, "right");
        assert!((miss - 0.003).abs() < 1e-9, "miss {miss}");
        assert!((p.x - 0.1).abs() < 1e-9);
        assert!(shell.signed_distance(&p).0.abs() < 1e-9);
    }

    #[test]
    fn random_lines_through_surface_points_enter_where_they_should() {
        let mut rng = Rng::seed(11);
        for shell in [paper_box(), curved_shell()] {
            let mut checked = 0;
            while checked < 2000 {
                // A random point on the surface: shoot a ray from the inside.
                let dir = rng.unit_vector();
                let hit = shell.clip_line(&shell.interior(), &dir).unwrap();
                let p = shell.interior() + dir * hit.exit_s;
                let n = shell.surfaces()[hit.exit_surface].outward_normal(&p);
                // A random inward force: within 60 degrees of -n.
                let f = -n + rng.unit_vector() * rng.uniform(0.0, 0.8);
                if f.dot(&n) > -0.3 {
                    continue;
                }
                let d = f.normalize();
                let origin = p - d * 0.7; // anywhere along the line
                let back = shell.clip_line(&origin, &d).unwrap();
                let q = origin + d * back.enter_s;
                assert!((q - p).norm() < 1e-9, "entered at {q:?}, expected {p:?}");
                assert!(shell.signed_distance(&q).0.abs() < 1e-9);
                checked += 1;
            }
        }
    }

    #[test]
    fn the_mesh_lies_on_the_surface_and_encloses_the_shells_volume() {
        let b = paper_box();
        let m = b.mesh(8);
        assert_eq!(m.triangles.len(), 12 * 64);
        for v in &m.vertices {
            assert!(b.signed_distance(v).0.abs() < 1e-12, "{v:?} off the box");
        }
        let exact = 0.2 * 0.101 * 0.107;
        assert!(
            (m.volume() - exact).abs() < 1e-12 * exact.max(1.0),
            "{}",
            m.volume()
        );
        // A curved shell: every vertex on it, the volume converging from
        // below (a convex polyhedron inscribed in a convex solid) to the
        // Monte Carlo estimate.
        let c = curved_shell();
        let coarse = c.mesh(4).volume();
        let fine = c.mesh(32);
        for v in &fine.vertices {
            assert!(c.signed_distance(v).0.abs() < 1e-9, "{v:?} off the shell");
        }
        let mut rng = Rng::seed(5);
        let (lo, hi) = (Vec3::new(-0.1, -0.05, 0.0), Vec3::new(0.1, 0.05, 0.12));
        let samples = 200_000;
        let inside = (0..samples)
            .filter(|_| {
                let p = Vec3::new(
                    rng.uniform(lo.x, hi.x),
                    rng.uniform(lo.y, hi.y),
                    rng.uniform(lo.z, hi.z),
                );
                c.signed_distance(&p).0 < 0.0
            })
            .count();
        let estimate = (hi - lo).product() * inside as f64 / samples as f64;
        assert!(coarse < fine.volume() && fine.volume() < estimate * 1.01);
        assert!(
            fine.volume() > estimate * 0.98,
            "{} vs {estimate}",
            fine.volume()
        );
    }

    #[test]
    fn bad_shells_are_refused_with_the_reason() {
        let open = vec![Surface {
            name: "floor".into(),
            shape: SurfaceShape::Plane {
                normal: -Vec3::z(),
                offset: 0.0,
            },
            touchable: true,
        }];
        let err = Shell::new(open, Vec3::new(0.0, 0.0, 0.1)).unwrap_err();
        assert!(matches!(err, ShellError::Unbounded { .. }), "{err}");

        let err = Shell::cuboid(Vec3::new(0.1, 0.0, 0.0), Vec3::new(-0.1, 0.1, 0.1)).unwrap_err();
        assert!(matches!(err, ShellError::InteriorOutside { .. }), "{err}");

        let mut s = box_surfaces(Vec3::new(-0.1, -0.1, 0.0), Vec3::new(0.1, 0.1, 0.1));
        s[0].shape = SurfaceShape::Plane {
            normal: Vec3::new(2.0, 0.0, 0.0),
            offset: 0.1,
        };
        let err = Shell::new(s, Vec3::new(0.0, 0.0, 0.05)).unwrap_err();
        assert!(err.to_string().contains("right"), "{err}");
    }
}
