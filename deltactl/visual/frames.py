"""Frames written as a GIF, an MP4 or one PNG, whole or not at all.

:func:`write_frames` writes a GIF (Pillow), an MP4 (H.264 through the ffmpeg binary in the
``imageio-ffmpeg`` wheel) or one PNG under a temporary name and renames it into place, so
the output is whole or absent.
"""

import os
import tempfile

import numpy as np

from deltactl.fileio import file_mode

__all__ = ["write_frames", "GIF_MAX_FPS"]

#: GIF delays are hundredths of a second, and browsers slow delays below 2/100 s.
GIF_MAX_FPS = 50


def write_frames(frames, out, fps):
    """Write ``frames``, (H, W, 3) RGB or (H, W, 4) opaque RGBA uint8 arrays, to ``out`` atomically.

    ``out`` ends in .gif, .mp4 or .png (the first frame only); ``fps`` is in frames per second.
    """
    ext = out.suffix.lower()
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=f".partial{ext}", dir=out.parent)
    os.close(fd)
    try:
        if ext == ".mp4":
            _write_mp4(frames, tmp, fps)
        else:
            _write_pillow(frames, tmp, fps, ext)
        os.chmod(tmp, file_mode())
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _write_pillow(frames, path, fps, ext):
    """PNG of the first frame, or a GIF: one shared palette, unchanged pixels transparent (small, fast)."""
    from PIL import Image

    rgb = [Image.fromarray(np.ascontiguousarray(f)).convert("RGB") for f in frames]
    if ext == ".png":
        rgb[0].save(path, format="PNG", optimize=True)
        return
    # One palette for all frames (255 colours leave an index free for transparency), from three frames.
    probe = np.concatenate([np.asarray(rgb[i]) for i in sorted({0, len(rgb) // 2, len(rgb) - 1})])
    palette = Image.fromarray(probe).quantize(255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in rgb]
    ticks = np.round(np.arange(len(frames) + 1) * 100 / fps)  # hundredths of a second, no drift
    delays = [int(10 * d) for d in np.maximum(np.diff(ticks), 2)]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=delays, loop=0,
                   optimize=True)


def _write_mp4(frames, path, fps):
    import imageio_ffmpeg

    h, w = frames[0].shape[:2]
    fmt = "rgba" if frames[0].shape[2] == 4 else "rgb24"
    writer = imageio_ffmpeg.write_frames(path, (w, h), fps=fps, codec="libx264", pix_fmt_in=fmt,
                                         pix_fmt_out="yuv420p", quality=None, macro_block_size=16,
                                         ffmpeg_log_level="error", output_params=["-crf", "20", "-f", "mp4"])
    writer.send(None)
    try:
        for f in frames:
            writer.send(np.ascontiguousarray(f))
    finally:
        writer.close()
