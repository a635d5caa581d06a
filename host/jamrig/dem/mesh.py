"""ASCII STL meshes of the DEM model: the cube, the container bottom with the cube's hole, the top plate."""

from __future__ import annotations

from collections.abc import Iterable

Vec = tuple[float, float, float]
Tri = tuple[Vec, Vec, Vec]


def _normal(t: Tri) -> Vec:
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = t
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    n = (nx * nx + ny * ny + nz * nz) ** 0.5
    return (nx / n, ny / n, nz / n)


def stl_text(name: str, triangles: Iterable[Tri]) -> str:
    """ASCII STL of the triangles (normals from the vertex order, right-handed)."""
    out = [f"solid {name}"]
    for t in triangles:
        nx, ny, nz = _normal(t)
        out.append(f"  facet normal {nx:.6g} {ny:.6g} {nz:.6g}")
        out.append("    outer loop")
        out += [f"      vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in t]
        out.append("    endloop")
        out.append("  endfacet")
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


def _quad(a: Vec, b: Vec, c: Vec, d: Vec) -> list[Tri]:
    """Two triangles of the quad a-b-c-d (counter-clockwise seen from the normal side)."""
    return [(a, b, c), (a, c, d)]


def cube_triangles(edge_m: float) -> list[Tri]:
    """Closed cube centred on the z axis, top face at z = 0, bottom at z = -edge; outward normals."""
    h = edge_m / 2.0
    z0, z1 = -edge_m, 0.0
    p = {(i, j, k): (sx * h, sy * h, z) for i, sx in ((0, -1), (1, 1)) for j, sy in ((0, -1), (1, 1))
         for k, z in ((0, z0), (1, z1))}
    tris: list[Tri] = []
    tris += _quad(p[0, 0, 1], p[1, 0, 1], p[1, 1, 1], p[0, 1, 1])  # top, +z
    tris += _quad(p[0, 0, 0], p[0, 1, 0], p[1, 1, 0], p[1, 0, 0])  # bottom, -z
    tris += _quad(p[0, 0, 0], p[1, 0, 0], p[1, 0, 1], p[0, 0, 1])  # -y
    tris += _quad(p[1, 1, 0], p[0, 1, 0], p[0, 1, 1], p[1, 1, 1])  # +y
    tris += _quad(p[0, 1, 0], p[0, 0, 0], p[0, 0, 1], p[0, 1, 1])  # -x
    tris += _quad(p[1, 0, 0], p[1, 1, 0], p[1, 1, 1], p[1, 0, 1])  # +x
    return tris


def bottom_triangles(container_edge_m: float, hole_edge_m: float) -> list[Tri]:
    """Container bottom at z = 0, normal +z, with a centred square hole for the cube.

    A conforming 3 x 3 grid of quads with the centre one left out (no T-junctions).
    """
    a, b = container_edge_m / 2.0, hole_edge_m / 2.0
    xs = (-a, -b, b, a)
    tris: list[Tri] = []
    for i in range(3):
        for j in range(3):
            if i == 1 and j == 1:
                continue
            x0, x1, y0, y1 = xs[i], xs[i + 1], xs[j], xs[j + 1]
            tris += _quad((x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0))
    return tris


def plate_triangles(edge_m: float) -> list[Tri]:
    """Square top plate at z = 0 covering the container, normal -z (facing the bed below)."""
    a = edge_m / 2.0
    return _quad((-a, -a, 0.0), (-a, a, 0.0), (a, a, 0.0), (a, -a, 0.0))
