//! Ray casting against the solids scenes are built from: convex polygons, capped cylinders on
//! any axis, spheres, oriented boxes and vertical cone frustums. Each shape also gives a
//! bounding circle in the floor plane so the LiDAR simulator can skip shapes a column of beams
//! cannot reach.

pub type V3 = [f64; 3];

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub fn add_scaled(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}
pub fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}

/// Rotates `v` about the unit axis `k` by `angle` (Rodrigues).
pub fn rotate(v: V3, k: V3, angle: f64) -> V3 {
    let (s, c) = angle.sin_cos();
    let kxv = cross(k, v);
    let kv = dot(k, v);
    [
        v[0] * c + kxv[0] * s + k[0] * kv * (1.0 - c),
        v[1] * c + kxv[1] * s + k[1] * kv * (1.0 - c),
        v[2] * c + kxv[2] * s + k[2] * kv * (1.0 - c),
    ]
}

#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A flat convex polygon, vertices in order.
    Polygon {
        verts: Vec<V3>,
        normal: V3,
    },
    /// A solid cylinder from `a` to `b` with flat caps.
    Cylinder {
        a: V3,
        b: V3,
        r: f64,
    },
    Sphere {
        c: V3,
        r: f64,
    },
    /// A box centred on `c` with orthonormal `axes` and half sizes `half`.
    Box {
        c: V3,
        axes: [V3; 3],
        half: V3,
    },
    /// A vertical frustum over (x, y): radius `r0` at `z0`, `r1` at `z1`, top cap closed.
    Cone {
        xy: [f64; 2],
        z0: f64,
        r0: f64,
        z1: f64,
        r1: f64,
    },
}

impl Shape {
    pub fn polygon(verts: Vec<V3>) -> Shape {
        let normal = norm(cross(sub(verts[1], verts[0]), sub(verts[2], verts[0])));
        Shape::Polygon { verts, normal }
    }

    /// A flat rectangle centred on `c`, spanned by the unit vectors `u` and `v` (half sizes).
    pub fn rectangle(c: V3, u: V3, hu: f64, v: V3, hv: f64) -> Shape {
        let corner = |a: f64, b: f64| add_scaled(add_scaled(c, u, a * hu), v, b * hv);
        Shape::polygon(vec![
            corner(-1.0, -1.0),
            corner(1.0, -1.0),
            corner(1.0, 1.0),
            corner(-1.0, 1.0),
        ])
    }

    /// A box standing level, turned `yaw` about the vertical, its base at `z0`.
    pub fn level_box(centre: [f64; 2], size: V3, yaw: f64, z0: f64) -> Shape {
        let (s, c) = yaw.sin_cos();
        Shape::Box {
            c: [centre[0], centre[1], z0 + size[2] / 2.0],
            axes: [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]],
            half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
        }
    }

    pub fn vertical_cylinder(xy: [f64; 2], r: f64, z0: f64, z1: f64) -> Shape {
        Shape::Cylinder {
            a: [xy[0], xy[1], z0],
            b: [xy[0], xy[1], z1],
            r,
        }
    }

    /// Centre and radius of a circle in the floor plane holding the shape's footprint.
    pub fn bounds_xy(&self) -> ([f64; 2], f64) {
        let circle = |pts: &[[f64; 2]]| {
            let n = pts.len() as f64;
            let c = pts
                .iter()
                .fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
            let r = pts
                .iter()
                .map(|p| (p[0] - c[0]).hypot(p[1] - c[1]))
                .fold(0.0, f64::max);
            (c, r)
        };
        match self {
            Shape::Polygon { verts, .. } => {
                circle(&verts.iter().map(|v| [v[0], v[1]]).collect::<Vec<_>>())
            }
            Shape::Cylinder { a, b, r } => {
                let (c, rr) = circle(&[[a[0], a[1]], [b[0], b[1]]]);
                (c, rr + r)
            }
            Shape::Sphere { c, r } => ([c[0], c[1]], *r),
            Shape::Box { c, axes, half } => {
                let ext = (0..2)
                    .map(|k| (0..3).map(|i| (axes[i][k] * half[i]).abs()).sum::<f64>())
                    .collect::<Vec<_>>();
                ([c[0], c[1]], ext[0].hypot(ext[1]))
            }
            Shape::Cone { xy, r0, r1, .. } => (*xy, r0.max(*r1)),
        }
    }

    /// Distance along the ray `o + t d` (`d` unit) to the first hit in front of `o`.
    pub fn hit(&self, o: V3, d: V3) -> Option<f64> {
        match self {
            Shape::Polygon { verts, normal } => hit_polygon(verts, *normal, o, d),
            Shape::Cylinder { a, b, r } => hit_cylinder(*a, *b, *r, o, d),
            Shape::Sphere { c, r } => {
                let w = sub(o, *c);
                let bq = dot(w, d);
                let disc = bq * bq - (dot(w, w) - r * r);
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                [-bq - s, -bq + s].into_iter().find(|t| *t > 1e-9)
            }
            Shape::Box { c, axes, half } => {
                let w = sub(o, *c);
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                for k in 0..3 {
                    let (ok, dk) = (dot(w, axes[k]), dot(d, axes[k]));
                    if dk.abs() < 1e-12 {
                        if ok.abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let (p, q) = ((-half[k] - ok) / dk, (half[k] - ok) / dk);
                    t0 = t0.max(p.min(q));
                    t1 = t1.min(p.max(q));
                }
                (t0 <= t1 && t0 > 1e-9).then_some(t0)
            }
            Shape::Cone { xy, z0, r0, z1, r1 } => hit_cone(*xy, *z0, *r0, *z1, *r1, o, d),
        }
    }
}

fn hit_polygon(verts: &[V3], normal: V3, o: V3, d: V3) -> Option<f64> {
    let den = dot(normal, d);
    if den.abs() < 1e-12 {
        return None;
    }
    let t = dot(normal, sub(verts[0], o)) / den;
    if t <= 0.0 {
        return None;
    }
    let p = add_scaled(o, d, t);
    let n = verts.len();
    let mut sign = 0.0;
    for i in 0..n {
        let e = sub(verts[(i + 1) % n], verts[i]);
        let c = dot(cross(e, sub(p, verts[i])), normal);
        if sign == 0.0 {
            sign = c.signum();
        } else if c * sign < 0.0 {
            return None;
        }
    }
    Some(t)
}

fn hit_cylinder(a: V3, b: V3, r: f64, o: V3, d: V3) -> Option<f64> {
    let axis = sub(b, a);
    let len = dot(axis, axis).sqrt();
    if len < 1e-12 {
        return None;
    }
    let u = [axis[0] / len, axis[1] / len, axis[2] / len];
    let w = sub(o, a);
    let (du, wu) = (dot(d, u), dot(w, u));
    let dp = add_scaled(d, u, -du);
    let wp = add_scaled(w, u, -wu);
    let mut best = f64::INFINITY;
    let qa = dot(dp, dp);
    if qa > 1e-14 {
        let qb = 2.0 * dot(wp, dp);
        let qc = dot(wp, wp) - r * r;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)] {
                let h = wu + t * du;
                if t > 1e-9 && (0.0..=len).contains(&h) {
                    best = best.min(t);
                    break;
                }
            }
        }
    }
    if du.abs() > 1e-12 {
        for h in [0.0, len] {
            let t = (h - wu) / du;
            if t > 1e-9 && t < best {
                let q = add_scaled(wp, dp, t);
                if dot(q, q) <= r * r {
                    best = t;
                }
            }
        }
    }
    best.is_finite().then_some(best)
}

fn hit_cone(xy: [f64; 2], z0: f64, r0: f64, z1: f64, r1: f64, o: V3, d: V3) -> Option<f64> {
    let k = (r1 - r0) / (z1 - z0);
    let (ox, oy) = (o[0] - xy[0], o[1] - xy[1]);
    let q0 = r0 + k * (o[2] - z0);
    let q1 = k * d[2];
    let a = d[0] * d[0] + d[1] * d[1] - q1 * q1;
    let b = 2.0 * (ox * d[0] + oy * d[1] - q0 * q1);
    let c = ox * ox + oy * oy - q0 * q0;
    let mut roots = Vec::with_capacity(2);
    if a.abs() < 1e-12 {
        if b.abs() > 1e-12 {
            roots.push(-c / b);
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            let (t1, t2) = ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a));
            roots.push(t1.min(t2));
            roots.push(t1.max(t2));
        }
    }
    let mut best = f64::INFINITY;
    for t in roots {
        let z = o[2] + t * d[2];
        if t > 1e-9 && z >= z0 && z <= z1 && q0 + q1 * t >= 0.0 {
            best = best.min(t);
        }
    }
    if d[2].abs() > 1e-12 && r1 > 0.0 {
        let t = (z1 - o[2]) / d[2];
        let (x, y) = (ox + t * d[0], oy + t * d[1]);
        if t > 1e-9 && t < best && x * x + y * y <= r1 * r1 {
            best = t;
        }
    }
    best.is_finite().then_some(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shape is hit where a brute-force march along the ray first enters it.
    #[test]
    fn hits_match_a_ray_march() {
        type Inside = Box<dyn Fn(V3) -> bool>;
        let inside: Vec<(Shape, Inside)> = vec![
            (
                Shape::Cylinder {
                    a: [3.0, 0.2, -1.0],
                    b: [3.3, -0.1, 0.5],
                    r: 0.1,
                },
                Box::new(|p: V3| {
                    let (a, b) = ([3.0, 0.2, -1.0], [3.3, -0.1, 0.5]);
                    let ax = sub(b, a);
                    let l = dot(ax, ax).sqrt();
                    let u = [ax[0] / l, ax[1] / l, ax[2] / l];
                    let w = sub(p, a);
                    let h = dot(w, u);
                    let q = add_scaled(w, u, -h);
                    (0.0..=l).contains(&h) && dot(q, q) <= 0.01
                }),
            ),
            (
                Shape::Sphere {
                    c: [4.0, 0.1, 0.0],
                    r: 0.3,
                },
                Box::new(|p: V3| dot(sub(p, [4.0, 0.1, 0.0]), sub(p, [4.0, 0.1, 0.0])) <= 0.09),
            ),
            (
                Shape::level_box([3.5, 0.0], [0.4, 0.2, 0.5], 0.7, -0.4),
                Box::new(|p: V3| {
                    let (s, c) = 0.7f64.sin_cos();
                    let (x, y) = (p[0] - 3.5, p[1]);
                    let (lx, ly) = (c * x + s * y, -s * x + c * y);
                    lx.abs() <= 0.2 && ly.abs() <= 0.1 && (-0.4..=0.1).contains(&p[2])
                }),
            ),
            (
                Shape::Cone {
                    xy: [3.0, 0.0],
                    z0: -0.8,
                    r0: 0.3,
                    z1: 0.2,
                    r1: 0.05,
                },
                Box::new(|p: V3| {
                    let rr = 0.3 + (0.05 - 0.3) * (p[2] + 0.8);
                    (-0.8..=0.2).contains(&p[2]) && (p[0] - 3.0).hypot(p[1]) <= rr
                }),
            ),
        ];
        let o = [0.0, 0.0, 0.0];
        for (shape, is_in) in &inside {
            let mut checked = 0;
            for i in 0..40 {
                for j in 0..40 {
                    let az = -0.2 + 0.4 * i as f64 / 39.0;
                    let el = -0.35 + 0.5 * j as f64 / 39.0;
                    let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                    let march = (0..60_000)
                        .map(|k| k as f64 * 1e-4)
                        .find(|t| is_in(add_scaled(o, d, *t)));
                    let got = shape.hit(o, d);
                    match (march, got) {
                        (None, None) => {}
                        (Some(m), Some(g)) => {
                            assert!((m - g).abs() < 2e-4, "{shape:?}: march {m} vs hit {g}");
                            checked += 1;
                        }
                        (Some(m), None) => {
                            // A grazing ray may clip a sliver thinner than the march's step.
                            assert!(
                                !is_in(add_scaled(o, d, m + 2e-3)),
                                "{shape:?}: march {m}, no hit"
                            );
                        }
                        (None, Some(g)) => {
                            assert!(
                                is_in(add_scaled(o, d, g + 1e-7)),
                                "{shape:?}: hit {g} in nothing"
                            );
                        }
                    }
                    let (c, r) = shape.bounds_xy();
                    if let Some(t) = got {
                        let p = add_scaled(o, d, t);
                        assert!((p[0] - c[0]).hypot(p[1] - c[1]) <= r + 1e-9);
                    }
                }
            }
            assert!(checked > 20, "{shape:?}: only {checked} hits");
        }
    }
}
