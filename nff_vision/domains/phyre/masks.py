"""Per-object masks of PHYRE scenes, rasterised from each object's exact shapes and pose.

Colour cannot separate objects (most templates repeat colours) and connected components merge touching
objects, so masks are drawn from geometry: the body-frame polygons and circles phyre itself builds for an
object (``PhyreWorker.geometry``), placed at the body pose of each frame. A pixel belongs to a shape when
its centre ``(col + 0.5, row + 0.5)`` lies inside it, boundary included — phyre's own rule: every mask
equals ``phyre.objects_util.featurized_objects_vector_to_raster`` of that object alone, and the masks'
union equals the non-background pixels of the simulator's image (tests/phyre/test_masks.py).

Coordinates are phyre's: pixels, x to the right, y up, row 0 of an image at the bottom of the scene.
"""
from __future__ import annotations

import dataclasses

import numpy as np

SIZE = 256

# phyre's colour codes and the RGB values of phyre's own viewer (phyre.vis)
COLOR_NAMES = ("white", "red", "green", "blue", "purple", "gray", "black")
PALETTE = np.array([[0xFF, 0xFF, 0xFF], [0xF3, 0x4F, 0x46], [0x6B, 0xCE, 0xBB], [0x18, 0x77, 0xF2],
                    [0x4B, 0x4A, 0xA4], [0xB9, 0xCA, 0xD2], [0x00, 0x00, 0x00]], np.uint8)


@dataclasses.dataclass
class ObjectShapes:
    """Body-frame geometry of the N objects of one scene (px), packed.

    Attributes:
        vertices: ``[V, 2]`` convex polygon vertices, counter-clockwise, polygon after polygon.
        poly_start: ``[P + 1]`` offsets of each polygon into ``vertices``.
        poly_object: ``[P]`` owning object of each polygon.
        circle_object: ``[C]`` owning object of each circle (centred on the body origin).
        circle_radius: ``[C]`` radii.
    """

    vertices: np.ndarray
    poly_start: np.ndarray
    poly_object: np.ndarray
    circle_object: np.ndarray
    circle_radius: np.ndarray

    FIELDS = ("vertices", "poly_start", "poly_object", "circle_object", "circle_radius")

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str = "") -> "ObjectShapes":
        return cls(**{f: np.asarray(arrays[prefix + f]) for f in cls.FIELDS})

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {prefix + f: getattr(self, f) for f in self.FIELDS}

    @property
    def n_objects(self) -> int:
        owners = np.concatenate([self.poly_object, self.circle_object])
        return int(owners.max()) + 1 if len(owners) else 0

    def with_ball(self, radius: float) -> "ObjectShapes":
        """These shapes plus a circle of ``radius`` as the next object (phyre appends the placed ball)."""
        return dataclasses.replace(self, circle_object=np.append(self.circle_object, self.n_objects),
                                   circle_radius=np.append(self.circle_radius, radius))

    def polygons(self, n: int) -> list[np.ndarray]:
        return [self.vertices[self.poly_start[p]:self.poly_start[p + 1]]
                for p in np.flatnonzero(self.poly_object == n)]

    def radii(self, n: int) -> np.ndarray:
        return self.circle_radius[self.circle_object == n]


def _window(points: np.ndarray, size: int) -> tuple[slice, slice] | None:
    """Rows and columns whose pixel centres can fall inside the hull of ``points`` [K, 2]."""
    lo = np.floor(points.min(0) - 1).astype(int).clip(0, size)
    hi = np.ceil(points.max(0) + 1).astype(int).clip(0, size)
    if (hi <= lo).any():
        return None
    return slice(lo[1], hi[1]), slice(lo[0], hi[0])


def _circle(canvas: np.ndarray, x0: float, y0: float, radius: float) -> None:
    """ORs a disc into ``canvas``. Row by row, pixel centres with ``dx² <= r² - dy²`` (float32, as phyre), but
    a row is drawn only if the pixel column ``trunc(x0 - 0.5)`` is inside: phyre's rasteriser grows each row's
    span outward from that column, so a row whose chord misses it (the pole pixel of some discs) stays empty."""
    size = canvas.shape[0]
    win = _window(np.array([[x0 - radius, y0 - radius], [x0 + radius, y0 + radius]]), size)
    if win is None:
        return
    rows, cols = win
    f32 = np.float32
    cx, cy, r2 = f32(x0) - f32(0.5), f32(y0) - f32(0.5), f32(radius) * f32(radius)
    dy = np.arange(rows.start, rows.stop, dtype=f32)[:, None] - cy
    residual = r2 - dy * dy
    dx = np.arange(cols.start, cols.stop, dtype=f32)[None, :] - cx
    inside = dx * dx <= residual
    seed = f32(int(cx)) - cx  # int() truncates, as the C++ cast does
    inside &= seed * seed <= residual
    canvas[rows, cols] |= inside


def _polygon(canvas: np.ndarray, world: np.ndarray) -> None:
    """ORs a convex counter-clockwise polygon (``[K, 2]`` px) into ``canvas``: pixel centres inside or on it."""
    win = _window(world, canvas.shape[0])
    if win is None:
        return
    rows, cols = win
    py = np.arange(rows.start, rows.stop, dtype=np.float64)[:, None] + 0.5
    px = np.arange(cols.start, cols.stop, dtype=np.float64)[None, :] + 0.5
    inside = np.ones((len(py), px.shape[1]), bool)
    for (ax, ay), (bx, by) in zip(world, np.roll(world, -1, axis=0)):
        inside &= (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0
    canvas[rows, cols] |= inside


def draw_object(canvas: np.ndarray, shapes: ObjectShapes, n: int, pose: np.ndarray) -> None:
    """ORs object ``n`` at ``pose`` = (x, y, angle rad) of its body origin into ``canvas`` [H, W] bool."""
    x0, y0, angle = (float(v) for v in pose)
    c, s = np.cos(angle), np.sin(angle)
    for poly in shapes.polygons(n):
        _polygon(canvas, poly @ np.array([[c, s], [-s, c]]) + (x0, y0))
    for r in shapes.radii(n):
        _circle(canvas, x0, y0, float(r))


def rasterize(shapes: ObjectShapes, poses: np.ndarray, size: int = SIZE) -> np.ndarray:
    """Masks ``[T, N, size, size]`` bool of every object at body poses ``[T, N, 3]`` (x px, y px, angle rad).

    An object whose pose repeats the previous frame's (static objects, padded frames) is copied, not
    redrawn.
    """
    poses = np.asarray(poses, np.float64)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise ValueError(f"poses must be [T, N, 3] (x, y, angle); got shape {poses.shape}")
    if not np.isfinite(poses).all():
        raise ValueError("poses contain NaN or inf")
    T, N = poses.shape[:2]
    out = np.zeros((T, N, size, size), bool)
    for n in range(N):
        for t in range(T):
            if t and np.array_equal(poses[t, n], poses[t - 1, n]):
                out[t, n] = out[t - 1, n]
            else:
                draw_object(out[t, n], shapes, n, poses[t, n])
    return out


def compose(masks: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """Colour-code image(s) ``[..., H, W]`` uint8 from masks ``[..., N, H, W]`` and object colour codes ``[N]``;
    later objects are drawn over earlier ones, 0 (white) where no object is."""
    masks = np.asarray(masks, bool)
    image = np.zeros(masks.shape[:-3] + masks.shape[-2:], np.uint8)
    for n, code in enumerate(np.asarray(colors)):
        image[masks[..., n, :, :]] = code
    return image


def to_rgb(image: np.ndarray) -> np.ndarray:
    """phyre colour codes ``[..., H, W]`` → RGB ``[..., H, W, 3]`` uint8, flipped so that row 0 is the top."""
    return PALETTE[np.asarray(image)[..., ::-1, :]]


def object_colors(features: np.ndarray) -> np.ndarray:
    """Colour codes ``[N]`` (1 red … 6 black) from featurized objects ``[N, 14]`` (one-hot at 8..13)."""
    return np.argmax(np.asarray(features)[..., 8:14], axis=-1).astype(np.uint8) + 1
