"""Procedural textures: random rectangles and discs on a base colour, and the families of
domain randomisation (wood, carpet, tiles, marble, noise, stripes, text).

Lucas–Kanade needs corners everywhere the cameras look, so every surface of a world gets a
noise texture generated from the world's seed. A randomised world (`make_world(...,
randomize=True)`) draws each surface from one of `FAMILIES` instead (`procedural_texture`):
vectorised NumPy and OpenCV, a few milliseconds a texture, and seamless when tiled (their
periods divide the texture side). Textures travel to MuJoCo as in-memory PNG assets, never
as files.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class TextureStyle:
    """How one family of surfaces looks.

    Attributes:
        base_rgb: (3,) base colour, 0-255.
        spread: how far mark colours stray from the base, 0-255 per channel.
        n_marks: marks drawn on a texture.
        mark_px: (min, max) mark radius or half side, pixels.
        size_px: texture side, pixels.
        rect_fraction: share of marks that are rectangles (the rest are discs).
    """

    base_rgb: tuple[int, int, int]
    spread: int = 60
    n_marks: int = 400
    mark_px: tuple[int, int] = (2, 9)
    size_px: int = 256
    rect_fraction: float = 0.5


def _noise_draws(style: TextureStyle, rng: np.random.Generator) -> tuple:
    """Every random draw of `noise_texture`, in its order: pixel noise, mark centres, radii,
    colours, shapes and aspects."""
    n = style.size_px
    base = np.asarray(style.base_rgb, np.int16)
    pixel = rng.integers(-10, 11, (n, n, 1))
    centres = rng.integers(0, n, (style.n_marks, 2))
    radii = rng.integers(style.mark_px[0], style.mark_px[1] + 1, style.n_marks)
    colours = np.clip(
        base + rng.integers(-style.spread, style.spread + 1, (style.n_marks, 3)), 0, 255
    )
    is_rect = rng.random(style.n_marks) < style.rect_fraction
    aspect = rng.uniform(0.5, 2.0, style.n_marks)
    return pixel, centres, radii, colours, is_rect, aspect


def noise_texture(style: TextureStyle, rng: np.random.Generator) -> np.ndarray:
    """Draw one texture.

    Returns:
        (size_px, size_px, 3) uint8 RGB image.

    >>> img = noise_texture(TextureStyle((120, 90, 60)), np.random.default_rng(0))
    >>> img.shape, img.dtype.name
    ((256, 256, 3), 'uint8')
    """
    import cv2

    n = style.size_px
    base = np.asarray(style.base_rgb, np.int16)
    img = np.empty((n, n, 3), np.uint8)
    img[:] = base.astype(np.uint8)
    pixel, centres, radii, colours, is_rect, aspect = _noise_draws(style, rng)
    # Low-amplitude pixel noise so that flat areas between marks still have some gradient.
    img = np.clip(img + pixel, 0, 255).astype(np.uint8)
    for (x, y), r, colour, rect, a in zip(centres, radii, colours, is_rect, aspect, strict=True):
        c = tuple(int(v) for v in colour)
        if rect:
            hw, hh = max(1, int(r * a)), max(1, int(r / a))
            cv2.rectangle(img, (int(x - hw), int(y - hh)), (int(x + hw), int(y + hh)), c, -1)
        else:
            cv2.circle(img, (int(x), int(y)), int(r), c, -1, lineType=cv2.LINE_AA)
    return img


def skip_noise_texture(style: TextureStyle, rng: np.random.Generator) -> None:
    """Advance `rng` exactly as `noise_texture(style, rng)` does, without painting.

    A randomised world paints its surfaces from its own generator but skips the plain
    textures' draws on the layout generator, so that it keeps the plain world's layout.
    """
    _noise_draws(style, rng)


def jitter_style(style: TextureStyle, rng: np.random.Generator, amount: int = 50) -> TextureStyle:
    """Return `style` with its base colour shifted at random (domain randomisation)."""
    base = np.clip(np.asarray(style.base_rgb) + rng.integers(-amount, amount + 1, 3), 0, 255)
    return TextureStyle(
        base_rgb=tuple(int(v) for v in base),
        spread=style.spread,
        n_marks=int(style.n_marks * rng.uniform(0.7, 1.3)),
        mark_px=style.mark_px,
        size_px=style.size_px,
        rect_fraction=float(np.clip(style.rect_fraction + rng.uniform(-0.3, 0.3), 0, 1)),
    )


#: texture families of domain randomisation (`procedural_texture`)
FAMILIES = ("wood", "carpet", "tiles", "marble", "noise", "stripes", "text")

_WORDS = (
    "EXIT", "LAB 2", "NO ENTRY", "CAUTION", "FIRE DOOR", "Room 214", "KEEP CLEAR", "PUSH",
    "visavoid", "OFFICE", "STOP", "FRAGILE", "THIS SIDE UP", "B-12", "0800", "WiFi", "Meeting",
    "Quiet please", "Stairs", "Toilets", "Danger", "42", "Mon-Fri", "Level 3", "Parking",
)  # fmt: skip


def value_noise(
    size: int, cells: int, rng: np.random.Generator, *, cells_y: int | None = None
) -> np.ndarray:
    """Smooth random field that tiles seamlessly: a random grid, bicubically upsampled.

    Args:
        size: side of the field, pixels; `cells` and `cells_y` must divide it.
        cells: grid cells across x (the field's features are `size / cells` pixels wide).
        cells_y: grid cells across y (default `cells`); unequal counts stretch the features.

    Returns:
        (size, size) float32, about 0-1.
    """
    import cv2

    cy = cells if cells_y is None else cells_y
    grid = np.pad(rng.random((cy, cells), dtype=np.float32), 2, mode="wrap")
    # Bicubic to at most 16 pixels a cell (with a 2-cell wrapped margin, so that the field
    # tiles), then bilinear to the full size: a quarter of the cost of bicubic all the way.
    sx, sy = min(16, size // cells), min(16, size // cy)
    big = cv2.resize(grid, ((cells + 4) * sx, (cy + 4) * sy), interpolation=cv2.INTER_CUBIC)
    field = big[2 * sy : (cy + 2) * sy, 2 * sx : (cells + 2) * sx]
    if field.shape != (size, size):
        field = cv2.resize(field, (size, size), interpolation=cv2.INTER_LINEAR)
    return field


def fbm(size: int, rng: np.random.Generator, cells: int = 4, octaves: int = 4) -> np.ndarray:
    """Fractal noise: `octaves` of `value_noise`, each twice as fine and half as strong.

    Returns:
        (size, size) float32 with mean 0 and values within about -1..1.
    """
    out = np.zeros((size, size), np.float32)
    for k in range(octaves):
        out += value_noise(size, min(cells << k, size), rng) * np.float32(0.5**k)
    out -= out.mean()
    return out / max(float(np.abs(out).max()), 1e-6)


def _grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 1) row and (1, n) column pixel indices."""
    i = np.arange(n)
    return i[:, None], i[None, :]


def _f32(v) -> np.float32:
    return np.float32(v)


def _paint(base, shade: np.ndarray, rng, grain: float) -> np.ndarray:
    """`base` (3,) scaled by `shade` (n, n) or (n, n, 3), plus per-pixel grain (uniform, std
    `grain` in 0-255 units) so that LK finds corners on flat areas too; (n, n, 3) uint8."""
    if shade.ndim == 2:
        shade = shade[..., None]
    n = shade.shape[0]
    img = np.asarray(base, np.float32) * shade
    noise = rng.random((n, n, 1), dtype=np.float32) - _f32(0.5)
    img += noise * _f32(grain * 3.4641)  # uniform on +-0.5 has std 1/sqrt(12)
    return np.clip(img, 0, 255).astype(np.uint8)


def _wood(rng, base, n):
    planks = int(rng.choice([2, 4, 8]))  # planks across the texture
    width = n // planks
    y, x = _grid(n)
    plank = y // width
    warp = value_noise(n, 2, rng, cells_y=32) * _f32(rng.uniform(1.0, 4.0))
    rings = _f32(rng.uniform(2.0, 8.0) / width)
    phase = (y % width).astype(np.float32) * rings + warp
    phase += rng.random(planks, dtype=np.float32)[plank]
    grain = (_f32(0.5) + _f32(0.5) * np.sin(_f32(2 * np.pi) * phase)) ** _f32(rng.uniform(1.0, 4.0))
    shade = _f32(1.0) - _f32(rng.uniform(0.15, 0.4)) * grain
    shade *= (1.0 + rng.uniform(-0.15, 0.15, planks).astype(np.float32))[plank]
    length = n // int(rng.choice([1, 2]))  # plank length: end joints, staggered per plank
    joints = ((x + rng.integers(0, n, planks)[plank]) % length < 2) | (y % width < 2)
    shade[joints] *= _f32(0.55)
    return _paint(base, shade, rng, 4.0)


def _carpet(rng, base, n):
    shade = _f32(1.0) + fbm(n, rng, 8, 3) * _f32(rng.uniform(0.05, 0.2))
    y, x = _grid(n)
    if rng.random() < 0.5:  # a woven or looped pattern
        w = _f32(2 * np.pi / int(rng.choice([8, 16, 32])))
        loops = np.sin(x.astype(np.float32) * w) * np.sin(y.astype(np.float32) * w)
        shade += _f32(rng.uniform(0.04, 0.15)) * loops
    if rng.random() < 0.3:  # carpet tiles laid in alternating directions
        k = int(rng.choice([2, 4]))
        shade[((y * k // n) + (x * k // n)) % 2 == 1] *= _f32(0.9)
    pile = rng.random((n, n, 3), dtype=np.float32) * _f32(0.2) + _f32(0.9)
    return _paint(base, shade[..., None] * pile, rng, rng.uniform(8.0, 20.0))


def _tiles(rng, base, n, surface: np.ndarray | None = None):
    k = int(rng.choice([2, 4, 8]))  # tiles across the texture
    t = n // k
    y, x = _grid(n)
    ty, tx = y // t, x // t
    shade = (1.0 + rng.uniform(-0.08, 0.08, (k, k)).astype(np.float32))[ty, tx]
    shade *= surface if surface is not None else _f32(1.0) + fbm(n, rng, 16, 2) * _f32(0.05)
    colour = np.asarray(base, np.float32) * shade[..., None]
    if rng.random() < 0.3:  # a checkerboard of two colours
        odd = (ty + tx) % 2 == 1
        colour[odd] = rng.uniform(30, 230, 3).astype(np.float32) * shade[odd][:, None]
    grout = int(rng.integers(1, 5))
    joint = ((x % t) < grout) | ((y % t) < grout)
    colour[joint] = rng.uniform(20, 90, 3) if rng.random() < 0.5 else rng.uniform(150, 230, 3)
    return _paint(np.ones(3), colour, rng, 3.0)


def _marble_shade(rng, n):
    """Veins: two sets of turbulent bands, one strong and sharp, one faint and finer."""
    y, x = _grid(n)
    shade = np.ones((n, n), np.float32)
    for strength, sharp in ((rng.uniform(0.25, 0.6), 10.0), (rng.uniform(0.1, 0.25), 30.0)):
        kx, ky = (int(v) for v in rng.integers(-2, 3, 2))
        phase = ((kx or 1) * x + ky * y).astype(np.float32) * _f32(2 * np.pi / n)
        phase += fbm(n, rng, 4, 4) * _f32(rng.uniform(1.5, 5.0))
        s = _f32(1.0) - np.abs(np.sin(phase))
        shade -= _f32(strength) * (s ** _f32(sharp * rng.uniform(0.6, 1.5)) + _f32(0.2) * s**2)
    return shade


def _marble(rng, base, n):
    if rng.random() < 0.5:  # marble floor tiles
        return _tiles(rng, base, n, surface=_marble_shade(rng, n))
    return _paint(base, _marble_shade(rng, n), rng, 2.0)


def _noise(rng, base, n):
    style = TextureStyle(
        tuple(int(v) for v in base),
        spread=int(rng.integers(25, 80)),
        n_marks=int(rng.integers(150, 900)),
        mark_px=(int(rng.integers(1, 4)), int(rng.integers(5, 14))),
        size_px=n,
        rect_fraction=float(rng.random()),
    )
    return noise_texture(style, rng)


def _stripes(rng, base, n):
    a, b = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2)][int(rng.integers(6))]
    periods = int(rng.integers(2, 17))
    y, x = _grid(n)
    phase = ((a * x + b * y) * periods % n).astype(np.float32) / _f32(n)
    k = int(rng.integers(2, 5))
    edges = np.cumsum(rng.dirichlet(np.ones(k))).astype(np.float32)
    palette = np.vstack([base, rng.uniform(20, 235, (k - 1, 3))]).astype(np.float32)
    colour = palette[np.minimum(np.searchsorted(edges, phase), k - 1)]
    colour *= (_f32(1.0) + fbm(n, rng, 8, 2) * _f32(0.06))[..., None]
    return _paint(np.ones(3), colour, rng, 4.0)


def _text(rng, base, n):
    import cv2

    img = _paint(base, _f32(1.0) + fbm(n, rng, 8, 2) * _f32(0.05), rng, 3.0)
    dark = float(np.mean(base)) > 110  # dark writing on light paper, light on dark
    fonts = (
        cv2.FONT_HERSHEY_SIMPLEX,
        cv2.FONT_HERSHEY_DUPLEX,
        cv2.FONT_HERSHEY_COMPLEX,
        cv2.FONT_HERSHEY_TRIPLEX,
        cv2.FONT_HERSHEY_PLAIN,
    )
    for _ in range(int(rng.integers(6, 24))):
        if rng.random() < 0.25:  # a label or a picture
            x0, y0 = (int(v) for v in rng.integers(0, n - 20, 2))
            x1, y1 = x0 + int(rng.integers(15, 120)), y0 + int(rng.integers(10, 80))
            cv2.rectangle(img, (x0, y0), (x1, y1), tuple(rng.uniform(0, 255, 3).tolist()), -1)
        word = _WORDS[int(rng.integers(len(_WORDS)))]
        if rng.random() < 0.3:
            word = "".join(rng.choice(list("ABCDEFGHJKLMNPRSTUVWXYZ0123456789"), 5))
        colour = rng.uniform(0, 90, 3) if dark else rng.uniform(160, 255, 3)
        if rng.random() < 0.3:
            colour = rng.uniform(0, 255, 3)
        cv2.putText(
            img,
            word,
            (int(rng.integers(-20, n - 30)), int(rng.integers(12, n))),
            fonts[int(rng.integers(len(fonts)))],
            float(rng.uniform(0.3, 1.5)),
            tuple(colour.tolist()),
            int(rng.integers(1, 4)),
            cv2.LINE_AA,
        )
    return img


_FAMILY_FUNCTIONS = {
    "wood": _wood,
    "carpet": _carpet,
    "tiles": _tiles,
    "marble": _marble,
    "noise": _noise,
    "stripes": _stripes,
    "text": _text,
}


def procedural_texture(
    family: str, base_rgb, rng: np.random.Generator, size_px: int = 256
) -> np.ndarray:
    """One texture of `family` (one of `FAMILIES`) around colour `base_rgb`.

    Args:
        family: wood (planks with grain and joints), carpet (fine pile, mottling, loops or
            carpet tiles), tiles (grout, per-tile tones, sometimes a checkerboard), marble
            (veins, sometimes as tiles), noise (rectangles and discs, as the plain worlds),
            stripes (2-4 colours at one of six angles) or text (signs, labels, words).
        base_rgb: (3,) main colour, 0-255.
        size_px: side, pixels; a power of two (the periods divide it, so tiling is seamless).

    Returns:
        (size_px, size_px, 3) uint8 RGB.

    Raises:
        ValueError: an unknown family, or a side that is not a power of two of 32 or more.

    >>> img = procedural_texture("marble", (200, 190, 195), np.random.default_rng(0), 64)
    >>> img.shape, img.dtype.name
    ((64, 64, 3), 'uint8')
    """
    if family not in _FAMILY_FUNCTIONS:
        raise ValueError(f"Texture family must be one of {FAMILIES}. Got {family!r}.")
    if size_px < 32 or size_px & (size_px - 1):
        raise ValueError(f"size_px must be a power of two, 32 or more. Got {size_px!r}.")
    base = np.clip(np.asarray(base_rgb, np.float64), 0, 255)
    return _FAMILY_FUNCTIONS[family](rng, base, int(size_px))


@dataclass
class TextureBank:
    """Named textures and materials of one scene, turned into MJCF and PNG assets.

    >>> bank = TextureBank()
    >>> bank.add("floor", TextureStyle((100, 100, 100), n_marks=10, size_px=32),
    ...          np.random.default_rng(0), repeat=(2, 2))
    'floor'
    >>> sorted(bank.assets())
    ['floor.png']
    """

    _entries: dict[str, tuple[np.ndarray, str, tuple[float, float], bool, str]] = field(
        default_factory=dict
    )

    def add(
        self,
        name: str,
        style: TextureStyle,
        rng: np.random.Generator,
        *,
        repeat: tuple[float, float] = (1.0, 1.0),
        kind: str = "2d",
        uniform: bool = False,
    ) -> str:
        """Generate a noise texture and a material of the same name; return the material name.

        Args:
            kind: "2d" for planes (tiled `repeat` times per metre when `uniform`), "cube"
                for boxes, cylinders and spheres.
            uniform: tile the texture per metre (MuJoCo `texuniform`) rather than per face.
        """
        return self.add_image(
            name, noise_texture(style, rng), repeat=repeat, kind=kind, uniform=uniform
        )

    def add_image(
        self,
        name: str,
        image: np.ndarray,
        *,
        repeat: tuple[float, float] = (1.0, 1.0),
        kind: str = "2d",
        uniform: bool = False,
        specular: float | None = None,
        shininess: float | None = None,
        emission: float | None = None,
    ) -> str:
        """Add a material of texture `image` ((N, N, 3) uint8 RGB); return its name.

        Args:
            repeat, kind, uniform: as in `add`.
            specular, shininess: the material's highlights, 0-1 (None: MuJoCo's defaults).
            emission: the material's own glow, 0-1 (None: MuJoCo's default, none).
        """
        if name in self._entries:
            raise ValueError(f"Texture {name!r} was added twice; material names must be unique.")
        extra = "".join(
            f' {key}="{value:.3g}"'
            for key, value in (
                ("specular", specular),
                ("shininess", shininess),
                ("emission", emission),
            )
            if value is not None
        )
        self._entries[name] = (image, kind, repeat, uniform, extra)
        return name

    def assets(self) -> dict[str, bytes]:
        """PNG bytes by file name, for `MjModel.from_xml_string(..., assets=...)`."""
        import cv2

        out = {}
        for name, (img, *_) in self._entries.items():
            ok, png = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
            if not ok:  # pragma: no cover - cv2 fails only on invalid arrays
                raise RuntimeError(f"PNG encoding of texture {name!r} failed")
            out[f"{name}.png"] = png.tobytes()
        return out

    def mjcf(self) -> str:
        """`<texture>` and `<material>` elements for the `<asset>` section."""
        lines = []
        for name, (_, kind, repeat, uniform, extra) in self._entries.items():
            lines.append(f'<texture name="{name}" type="{kind}" file="{name}.png"/>')
            extra = (' texuniform="true"' if uniform else "") + extra
            lines.append(
                f'<material name="{name}" texture="{name}" '
                f'texrepeat="{repeat[0]:g} {repeat[1]:g}"{extra}/>'
            )
        return "\n".join(lines)
