"""Procedural textures: random rectangles and discs on a base colour.

Lucas–Kanade needs corners everywhere the cameras look, so every surface of a world gets a
noise texture generated from the world's seed. Textures travel to MuJoCo as in-memory PNG
assets, never as files.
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
    # Low-amplitude pixel noise so that flat areas between marks still have some gradient.
    img = np.clip(img + rng.integers(-10, 11, (n, n, 1)), 0, 255).astype(np.uint8)
    centres = rng.integers(0, n, (style.n_marks, 2))
    radii = rng.integers(style.mark_px[0], style.mark_px[1] + 1, style.n_marks)
    colours = np.clip(
        base + rng.integers(-style.spread, style.spread + 1, (style.n_marks, 3)), 0, 255
    )
    is_rect = rng.random(style.n_marks) < style.rect_fraction
    aspect = rng.uniform(0.5, 2.0, style.n_marks)
    for (x, y), r, colour, rect, a in zip(centres, radii, colours, is_rect, aspect, strict=True):
        c = tuple(int(v) for v in colour)
        if rect:
            hw, hh = max(1, int(r * a)), max(1, int(r / a))
            cv2.rectangle(img, (int(x - hw), int(y - hh)), (int(x + hw), int(y + hh)), c, -1)
        else:
            cv2.circle(img, (int(x), int(y)), int(r), c, -1, lineType=cv2.LINE_AA)
    return img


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

    _entries: dict[str, tuple[np.ndarray, str, tuple[float, float], bool]] = field(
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
        """Generate a texture and a material of the same name; return the material name.

        Args:
            kind: "2d" for planes (tiled `repeat` times per metre when `uniform`), "cube"
                for boxes, cylinders and spheres.
            uniform: tile the texture per metre (MuJoCo `texuniform`) rather than per face.
        """
        if name in self._entries:
            raise ValueError(f"Texture {name!r} was added twice; material names must be unique.")
        self._entries[name] = (noise_texture(style, rng), kind, repeat, uniform)
        return name

    def assets(self) -> dict[str, bytes]:
        """PNG bytes by file name, for `MjModel.from_xml_string(..., assets=...)`."""
        import cv2

        out = {}
        for name, (img, _, _, _) in self._entries.items():
            ok, png = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
            if not ok:  # pragma: no cover - cv2 fails only on invalid arrays
                raise RuntimeError(f"PNG encoding of texture {name!r} failed")
            out[f"{name}.png"] = png.tobytes()
        return out

    def mjcf(self) -> str:
        """`<texture>` and `<material>` elements for the `<asset>` section."""
        lines = []
        for name, (_, kind, repeat, uniform) in self._entries.items():
            lines.append(f'<texture name="{name}" type="{kind}" file="{name}.png"/>')
            extra = ' texuniform="true"' if uniform else ""
            lines.append(
                f'<material name="{name}" texture="{name}" '
                f'texrepeat="{repeat[0]:g} {repeat[1]:g}"{extra}/>'
            )
        return "\n".join(lines)
