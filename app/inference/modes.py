"""The fusion modes: what each computes, which models it needs and which row of the paper it is."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class StereoSource(str, Enum):
    learned = "learned"      # MT-TW-SMNet's stereo branch, W convention
    classical = "classical"  # OpenCV StereoSGBM at tele resolution, T convention


# The mode a request gets when it names none: `auto`, which answers a street scene at the networks' disparity
# scale with `full` (the shipped networks are trained for streets) and every other scene with `prop`; chosen
# by cross-validation over scene groups per kind (docs/evaluation.md), when full's models are loaded. Otherwise
# `prop`, which needs no trained model with stereo=classical and beats row fill on both kinds of real scene.
DEFAULT_MODE = "auto"
FALLBACK_MODE = "prop"
# What `auto` runs: in a street scene (app.fusion.completion.street_scene), and elsewhere.
AUTO_STREET_MODE = "full"
AUTO_OTHER_MODE = "prop"

# Model names as they appear in model_store/ and in the X-Models header.
MT_TW_SMNET = "mt-tw-smnet"
RGBD_SIDENET = "rgbd-shg-sidenet"
SHG_FUSION = "shg-fusion"


@dataclass(frozen=True)
class FusionMode:
    name: str
    description: str
    paper_row: str
    models_learned: tuple[str, ...]    # models needed with stereo=learned
    models_classical: tuple[str, ...]  # models needed with stereo=classical

    def models(self, stereo: StereoSource) -> tuple[str, ...]:
        return self.models_learned if stereo == StereoSource.learned else self.models_classical


FUSION_MODES: dict[str, FusionMode] = {m.name: m for m in (
    FusionMode("sm", "Stereo estimate alone. Learned: MT-TW-SMNet's stereo branch over the full wide FOV. "
               "Classical: SGBM, valid only where it finds a match: inside the tele FOV and in the band right of "
               "it that the tele image also sees (NaN elsewhere).",
               "MT-TW-SMNet, Table I", (MT_TW_SMNET,), ()),
    FusionMode("side", "Single-image estimate of the wide image (MT-TW-SMNet's SIDE branch; the tele "
               "image is not used).", "SHG-SIDENet, Table I", (MT_TW_SMNET,), (MT_TW_SMNET,)),
    FusionMode("ds", "Decision selection: the stereo estimate where it is measured (the tele FOV; with "
               "SGBM also the band right of it, and SGBM's holes closed by the farther of their row's two "
               "nearest matches, the background an occlusion belongs to), "
               "the single-image estimate elsewhere.", "Decision selection (Sec. V-C)", (MT_TW_SMNET,), (MT_TW_SMNET,)),
    FusionMode("ds_fgs", "ds, then the Fast Global Smoother guided by the wide image replaces a strip "
               "around the tele border.", "DS + FGS, Table V", (MT_TW_SMNET,), (MT_TW_SMNET,)),
    FusionMode("prop", "The stereo estimate where it is measured and a classical completion elsewhere: "
               "background planes per band, a ground plane below the tele FOV and an edge-aware geodesic fill; in a "
               "street scene the FOV's rows continue sideways along the road and the street's walls, and "
               "upright objects continue down to the ground. Needs no trained model with stereo=classical.", "none (ours; a classical baseline)", (MT_TW_SMNET,), ()),
    FusionMode("rgbd", "RGBD-SHG-SIDENet fed with sparse samples (20 %) of the stereo estimate in the "
               "tele FOV.", "RGBD-SHG-SIDENet(MT), Table IV", (MT_TW_SMNET, RGBD_SIDENET), (RGBD_SIDENET,)),
    FusionMode("rgbd_ds", "rgbd, with the stereo estimate kept where it is measured (as in ds).",
               "RGBD-SHG-SIDENet(MT) + DS, Table VI", (MT_TW_SMNET, RGBD_SIDENET), (RGBD_SIDENET,)),
    FusionMode("shg", "SHG-Fusion of the rgbd estimate and the stereo estimate.",
               "RGBD-SHG-SIDENet(MT) + MT-TW-SMNet + SHG, Table VI",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
    FusionMode("full", "shg, then decision selection with the stereo estimate where it is measured (as "
               "in ds): the paper's best pipeline.", "MT-TW Fusion: + SHG + DS, Table VI",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
    FusionMode("auto", "The default: full in a street scene (the ground plane in the tele FOV's bottom rows "
               "reaches its horizon inside the picture) whose measured disparity scale the networks were trained "
               "on, prop in every other scene (rooms, close-ups, small-baseline scenes), where the shipped "
               "networks, trained for streets, do worse than the classical completion. The answer names the "
               "mode that ran.", "none (ours: MT-TW Fusion on streets, prop elsewhere)",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
)}
