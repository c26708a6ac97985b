"""Frames written as a GIF, an MP4 or one PNG, whole or not at all.

:func:`write_frames` writes a GIF (Pillow), an MP4 (H.264 through the ffmpeg binary in the
``imageio-ffmpeg`` wheel) or one PNG under a temporary name and renames it into place, so
the output is whole or absent.  Frames stream to the encoder: memory does not grow with
the number of frames.
"""

import itertools
import os
import struct
import tempfile

import numpy as np

from deltactl.fileio import file_mode

__all__ = ["write_frames", "GIF_MAX_FPS"]

#: GIF delays are hundredths of a second, and browsers slow delays below 2/100 s.
GIF_MAX_FPS = 50


def write_frames(frames, out, fps, probe=None):
    """Write ``frames``, (H, W, 3) RGB or (H, W, 4) opaque RGBA uint8 arrays, to ``out`` atomically.

    ``out`` ends in .gif, .mp4 or .png (the first frame only); ``fps`` is in frames per second.
    ``frames`` may be any iterable: each frame is encoded and dropped as it comes, so memory
    does not grow with their number.  A GIF's one palette comes from the frames in ``probe``
    (default: the first frame).
    """
    ext = out.suffix.lower()
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=f".partial{ext}", dir=out.parent)
    os.close(fd)
    try:
        if ext == ".mp4":
            _write_mp4(frames, tmp, fps)
        else:
            _write_pillow(frames, tmp, fps, ext, probe)
        os.chmod(tmp, file_mode())
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _rgb(frame):
    from PIL import Image

    return Image.fromarray(np.ascontiguousarray(frame)).convert("RGB")


def _write_pillow(frames, path, fps, ext, probe=None):
    """PNG of the first frame, or a GIF written frame by frame (:func:`_write_gif`)."""
    from PIL import Image

    frames = iter(frames)
    first = _rgb(next(frames))
    if ext == ".png":
        first.save(path, format="PNG", optimize=True)
        return
    # One palette for all frames (255 colours leave an index free for transparency).
    probe = np.concatenate([np.asarray(_rgb(f)) for f in probe] if probe else [np.asarray(first)])
    palette = Image.fromarray(probe).quantize(255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    with open(path, "wb") as fp:
        _write_gif(fp, itertools.chain([first], (_rgb(f) for f in frames)), palette, fps)


def _write_gif(fp, images, palette, fps):
    """A looping GIF89a of RGB ``images`` on ``palette``; each frame only the pixels that changed.

    The unchanged pixels of a frame's bounding box of changes are the transparent index 255
    and every frame stays in place (disposal 1), so the frames compose to the full images.
    """
    from PIL import GifImagePlugin, Image

    colours = bytes(palette.getpalette()[:768]).ljust(768, b"\0")
    prev, k = None, 0
    for im in images:
        if prev is None:
            w, h = im.size
            fp.write(b"GIF89a" + struct.pack("<HHBBB", w, h, 0xF7, 0, 0) + colours)
            fp.write(b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # loop forever
        idx = np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE))
        delay = 10 * max(round((k + 1) * 100 / fps) - round(k * 100 / fps), 2)  # ms, no drift
        changed = np.ones(idx.shape, bool) if prev is None else idx != prev
        rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
        y0, y1, x0, x1 = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) if rows.size else (0, 1, 0, 1)
        part = idx[y0:y1, x0:x1].copy()
        part[~changed[y0:y1, x0:x1]] = 255
        frame = Image.fromarray(part, "P")
        frame.putpalette(colours)
        for chunk in GifImagePlugin.getdata(frame, offset=(int(x0), int(y0)), duration=delay, transparency=255,
                                            disposal=1):
            fp.write(chunk)
        prev, k = idx, k + 1
    fp.write(b";")


def _write_mp4(frames, path, fps):
    import imageio_ffmpeg

    frames = iter(frames)
    first = next(frames)
    h, w = first.shape[:2]
    fmt = "rgba" if first.shape[2] == 4 else "rgb24"
    writer = imageio_ffmpeg.write_frames(path, (w, h), fps=fps, codec="libx264", pix_fmt_in=fmt,
                                         pix_fmt_out="yuv420p", quality=None, macro_block_size=16,
                                         ffmpeg_log_level="error", output_params=["-crf", "20", "-f", "mp4"])
    writer.send(None)
    try:
        for f in itertools.chain([first], frames):
            writer.send(np.ascontiguousarray(f))
    finally:
        writer.close()
