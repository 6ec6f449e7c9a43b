"""The plan of a render: every decision the pipeline takes, one a step (a stage that ran or
was left out, a pass made or not), each with its reason and the facts it rests on. The
report's prose is rendered from the decisions (PROSE), so that tests and tools read the
reasons and the facts, never the text.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum


class Stage(Enum):
    """The pipeline's stages, in order; every decision belongs to one."""
    TRANSFORM = "transform"
    CLIP = "clip"
    SETUP = "setup"
    BIN = "bin"
    RASTER = "raster"
    RESOLVE = "resolve"
    POST = "post"


class Reason(Enum):
    """Why a step ran (``runs``) or was left out."""
    ALWAYS = ("every render runs it", True)
    REQUESTED = ("a pass or setting asks for it", True)
    NEEDED = ("the scene needs it", True)
    TRIANGLES_CROSS = ("a triangle crosses the near/far planes or the guard band", True)
    PASSES_ONLY = ("a passes-only render (RenderSettings.color False)", False)
    NOT_REQUESTED = ("no pass asks for it", False)
    NOTHING_CROSSES = ("no triangle crosses the near/far planes or the guard band", False)
    NO_VISIBLE_TEXTURE = ("no visible material has a texture", False)
    NO_MIP_FILTER = ("no texture filter selects a mip level", False)
    UNLIT = ("the lighting is UNLIT", False)
    NO_LIGHTS = ("the scene has no lights", False)
    NO_SPECULAR = ("some visible materials have k_s = 0", False)
    ONE_SAMPLE = ("anti-aliasing off: one sample per pixel", False)

    def __init__(self, meaning: str, runs: bool):
        self.meaning, self.runs = meaning, runs


@dataclass
class Decision:
    step: str                   # the report's line: "texture", "specular", "mist pass", ...
    stage: Stage
    reason: Reason
    facts: dict = field(default_factory=dict)
    seconds: float = 0.0
    note: str = ""              # a step outside the pipeline's prose table says itself what it did

    @property
    def ran(self) -> bool:
        return self.reason.runs

    @property
    def name(self) -> str:
        return self.step

    @property
    def detail(self) -> str:
        return self.note or prose(self)


def _transform(f):
    text = f"{f['triangles']} triangles"
    if f["averaged_normals"]:
        text += f", vertex normals averaged from faces for {f['averaged_normals']}"
    return text


def _texture_passes_only(f):
    if f["textured"]:
        return f"passes only: {f['textured']} textured materials left unsampled"
    return "passes only: no texture sampled"


def _shading_variant(f):
    if f["variant"] is None:
        return "lanes off (TESSERA_LANES=0): every pixel on the general path (double)"
    share = 100.0 * f["lane_pixels"] / f["covered"] if f["covered"] else 100.0
    return (f"{f['variant']} in 8 float32 lanes ({f['build']} build): {share:.1f} % of {f['covered']} covered "
            "pixels; the rest (anti-aliased edges, slivers, large uvs) on the general path (double)")


def _threads(f):
    if not f["pooled"]:
        return f"{f['threads']} per frame, started per call (TESSERA_POOL=0)"
    return f"{f['threads']} per frame: the calling one and pooled workers ({f['workers']} kept between frames)"


def _taa(f):
    if f["reprojected"] is None:
        how = "weight 1/n (the frame alone)"
    else:
        how = (f"history reprojected per object for {f['reprojected']:.0%} of the pixels, clipped to the 3x3 "
               "YCoCg neighbourhood where they moved")
    return f"{f['sub_frames']} Halton(2,3)-jittered sub-frames, {how}; time is all sub-frames"


# (step, reason) -> the report's text: a format string over the decision's facts, or a function of them
PROSE = {
    ("transform", Reason.ALWAYS): _transform,
    ("setup", Reason.ALWAYS): "{on_screen} on screen, {degenerate} zero-area after snapping, "
                              "{culled} back faces culled, {offscreen} off screen",
    ("clip", Reason.TRIANGLES_CROSS): "{cuts} times a triangle crossed a plane: {crossing} triangles clipped in "
                                      "homogeneous space (time within setup)",
    ("clip", Reason.NOTHING_CROSSES): "no triangle crosses the near/far planes or the guard band",
    ("bin", Reason.ALWAYS): "{pairs} triangle-tile pairs over {tiles} tiles",
    ("texture", Reason.NEEDED): "{textures} textures, mip pyramids packed",
    ("texture", Reason.PASSES_ONLY): _texture_passes_only,
    ("texture", Reason.NO_VISIBLE_TEXTURE): "no visible material has a texture: no sampling, no UV derivatives",
    ("uv derivatives", Reason.NEEDED): "analytic screen derivatives for trilinear mip selection (in raster+shade)",
    ("uv derivatives", Reason.NO_MIP_FILTER): "texture filter {filters} needs no mip level",
    ("passes only", Reason.REQUESTED): lambda f: (f"data passes {', '.join(f['passes']) or '(none)'}; colour work "
                                                  "left out (see the skipped lines)"),
    ("lighting", Reason.PASSES_ONLY): "passes only: no light loop, Combined is flat base colour + emission",
    ("lighting", Reason.UNLIT): "UNLIT: base colour + emission only",
    ("vertex colours", Reason.PASSES_ONLY): "passes only: not interpolated",
    ("light loop", Reason.NO_LIGHTS): "no lights: ambient and emission only",
    ("specular", Reason.NO_SPECULAR): "k_s = 0 for materials {materials}",
    ("vertex lighting", Reason.NEEDED): "Blinn-Phong at {points} corners",
    ("face lighting", Reason.NEEDED): "Blinn-Phong at {points} face centroids",
    ("raster+shade", Reason.ALWAYS): "{threads} threads, {samples} sample(s)/pixel, {shades} shades for "
                                     "{covered} covered pixels",
    ("shading variant", Reason.ALWAYS): _shading_variant,
    ("threads", Reason.ALWAYS): _threads,
    ("per-sample buffers", Reason.ONE_SAMPLE): "anti-aliasing off: one sample per pixel, shaded in place",
    ("distance pass", Reason.REQUESTED): "from depth along each pixel centre's ray (camera space)",
    ("position pass", Reason.REQUESTED): "world space, from depth along each pixel centre's ray",
    ("mist pass", Reason.REQUESTED): "start {start:g}, depth {depth:g}, falloff {falloff:g}, at each of the "
                                     "{samples} samples' own ray",
    ("vector pass", Reason.REQUESTED): "{motion}",
    ("taa", Reason.REQUESTED): _taa,
    ("cryptomatte", Reason.REQUESTED): lambda f: (f"{', '.join(f['types'])}: each sample's visible triangle "
                                                  f"({f['samples']} per pixel), ranked into {f['levels']} levels "
                                                  "when the layers are read"),
}


def prose(decision: Decision) -> str:
    """The report's text for ``decision``: its step's entry in PROSE, else its reason's meaning."""
    text = PROSE.get((decision.step, decision.reason))
    if text is None:
        return "not requested" if decision.reason is Reason.NOT_REQUESTED else decision.reason.meaning
    return text(decision.facts) if callable(text) else text.format(**decision.facts)


class Plan(list):
    """The decisions of one render, in the order they were taken."""

    def decision(self, step: str):
        """The last decision on ``step``, or None."""
        return next((d for d in reversed(self) if d.step == step), None)

    def reason(self, step: str):
        found = self.decision(step)
        return None if found is None else found.reason

    def facts(self, step: str) -> dict:
        found = self.decision(step)
        return {} if found is None else found.facts
