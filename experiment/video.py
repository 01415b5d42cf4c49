"""Encoding rendered frames with PyAV (FFmpeg): MP4 (H.264) and GIF videos, PNG stills.

    count = write_video(clip, Path("run.mp4"))          # the format from the file's suffix
    data = encode_video(clip, "gif")                    # the bytes, for an HTTP answer
    png = encode_png(image)

MP4 is H.264 (libx264, which PyAV's wheels ship; MPEG-4 part 2 where a build lacks it) in
yuv420p. GIF is FFmpeg's GIF encoder fed 8-bit paletted frames: one palette for the whole video,
made by Pillow's median cut from a few frames spread over it (GIF holds 256 colours per frame),
each frame then mapped onto it. PNG is FFmpeg's PNG encoder.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any, BinaryIO, Literal, get_args

import av
import numpy as np
from PIL import Image

from experiment.render import Clip, RenderError

VideoFormat = Literal["mp4", "gif"]
VIDEO_FORMATS: tuple[VideoFormat, ...] = get_args(VideoFormat)
MP4_QUALITY_CRF = "23"
"""libx264's constant rate factor: its default, visually clean for flat-shaded scenes."""
PALETTE_SAMPLE_FRAMES = 5
"""Frames, spread over the video, that the GIF's one palette is made from."""
GIF_COLOURS = 256
Progress = Callable[[int, int], None]
"""Called with (frames written, frame count) after each frame."""


def video_format_of(path: Path) -> VideoFormat:
    """The format a video file's suffix names; `RenderError` for any other suffix."""
    suffix = path.suffix.lower().lstrip(".")
    for known in VIDEO_FORMATS:
        if suffix == known:
            return known
    raise RenderError(
        f"{path}: unknown video type {path.suffix or '(no suffix)'!r}; give a file ending in "
        + " or ".join(f".{name}" for name in VIDEO_FORMATS)
    )


def mp4_codec() -> str:
    """The H.264 encoder when this FFmpeg build has it, else MPEG-4 part 2."""
    try:
        av.codec.Codec("libx264", "w")
    except (av.codec.codec.UnknownCodecError, ValueError):
        return "mpeg4"
    return "libx264"


def write_video(
    clip: Clip, out: Path | BinaryIO, video_format: VideoFormat | None = None,
    progress: Progress | None = None,
) -> int:  # fmt: skip
    """Encode every frame of `clip` into `out` (a path: its suffix gives the format unless
    `video_format` does); returns the number of frames written."""
    if video_format is None:
        if not isinstance(out, Path):
            raise RenderError("give the video format when writing to a stream")
        video_format = video_format_of(out)
    target: str | BinaryIO = str(out) if isinstance(out, Path) else out
    rate = Fraction(clip.settings.fps).limit_denominator(1000)
    with av.open(target, mode="w", format=video_format) as container:
        if video_format == "mp4":
            return _write_mp4(container, clip, rate, progress)
        return _write_gif(container, clip, rate, progress)


def encode_video(clip: Clip, video_format: VideoFormat, progress: Progress | None = None) -> bytes:
    """The bytes of `clip` encoded as `video_format`."""
    buffer = io.BytesIO()
    write_video(clip, buffer, video_format, progress)
    return buffer.getvalue()


def encode_png(image: np.ndarray) -> bytes:
    """The PNG file of an (H, W, 3) uint8 image."""
    buffer = io.BytesIO()
    with av.open(buffer, mode="w", format="image2pipe") as container:
        stream = _video_stream(container, "png", Fraction(1))
        stream.width, stream.height = image.shape[1], image.shape[0]
        stream.pix_fmt = "rgb24"
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        for packet in stream.encode(frame):
            container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return buffer.getvalue()


def _video_stream(
    container: av.container.OutputContainer, codec: str, rate: Fraction
) -> av.VideoStream:
    stream = container.add_stream(codec, rate=rate)
    if not isinstance(stream, av.VideoStream):  # every codec named here is a video codec
        raise RenderError(f"FFmpeg's {codec} is not a video encoder")
    return stream


def _write_mp4(container: av.container.OutputContainer, clip: Clip, rate: Fraction,
               progress: Progress | None) -> int:  # fmt: skip
    stream = _video_stream(container, mp4_codec(), rate)
    stream.width, stream.height = clip.settings.width_px, clip.settings.height_px
    stream.pix_fmt = "yuv420p"
    if stream.codec_context.name == "libx264":
        stream.options = {"crf": MP4_QUALITY_CRF, "preset": "veryfast"}

    def to_frame(image: np.ndarray) -> av.VideoFrame:
        return av.VideoFrame.from_ndarray(image, format="rgb24").reformat(format="yuv420p")

    return _encode(container, stream, clip, to_frame, progress)


def _write_gif(container: av.container.OutputContainer, clip: Clip, rate: Fraction,
               progress: Progress | None) -> int:  # fmt: skip
    stream = _video_stream(container, "gif", rate)
    stream.width, stream.height = clip.settings.width_px, clip.settings.height_px
    stream.pix_fmt = "pal8"
    palette_image, argb = _gif_palette(clip)

    def to_frame(image: np.ndarray) -> av.VideoFrame:
        indices = Image.fromarray(image).quantize(palette=palette_image, dither=Image.Dither.NONE)
        paletted: Any = (np.asarray(indices, dtype=np.uint8), argb)  # PyAV's pal8 pair
        return av.VideoFrame.from_ndarray(paletted, format="pal8")

    return _encode(container, stream, clip, to_frame, progress)


def _encode(
    container: av.container.OutputContainer,
    stream: Any,
    clip: Clip,
    to_frame: Callable[[np.ndarray], av.VideoFrame],
    progress: Progress | None,
) -> int:
    """Encode the clip's images in order (frame i at pts i), flush; the frame count."""
    for index, image in enumerate(clip.frames()):
        frame = to_frame(image)
        frame.pts = index
        for packet in stream.encode(frame):
            container.mux(packet)
        if progress is not None:
            progress(index + 1, clip.frame_count)
    for packet in stream.encode():
        container.mux(packet)
    return clip.frame_count


def _gif_palette(clip: Clip) -> tuple[Image.Image, np.ndarray]:
    """One palette for the whole video (a Pillow "P" image, and its (256, 4) ARGB table), made
    from frames spread over it."""
    count = min(PALETTE_SAMPLE_FRAMES, clip.frame_count)
    picks = np.unique(np.linspace(0, clip.frame_count - 1, count).round().astype(int))
    samples = np.concatenate([clip.frame(int(index)) for index in picks], axis=0)
    palette_image = Image.fromarray(samples).quantize(GIF_COLOURS, method=Image.Quantize.MEDIANCUT)
    rgb = np.zeros((GIF_COLOURS, 3), dtype=np.uint8)
    table = np.frombuffer(bytes(palette_image.getpalette() or []), dtype=np.uint8).reshape(-1, 3)
    rgb[: min(GIF_COLOURS, len(table))] = table[:GIF_COLOURS]
    argb = np.concatenate([np.full((GIF_COLOURS, 1), 255, dtype=np.uint8), rgb], axis=1)
    return palette_image, argb
