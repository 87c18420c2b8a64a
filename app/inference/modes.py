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
# What `auto` runs: in a street scene (app.fusion.completion.street_scene) at the street networks' scale, in
# a scene of small measured disparities (below AUTO_SMALL_SCALE_PX working px: a small baseline, a far scene,
# as on a phone), and elsewhere. The threshold was chosen by nested cross-validation in all five folds
# (docs/cross_validation.md, "A training recipe, cross-validated").
AUTO_STREET_MODE = "full"
AUTO_SMALL_SCALE_MODE = "anchored_ds"
AUTO_SMALL_SCALE_PX = 4.0
AUTO_OTHER_MODE = "prop"

# Model names as they appear in model_store/ and in the X-Models header.
MT_TW_SMNET = "mt-tw-smnet"
RGBD_SIDENET = "rgbd-shg-sidenet"
SHG_FUSION = "shg-fusion"
# RGBD-SHG-SIDENet (the same architecture) trained on streets, rooms and ETH3D, its disparity inputs anchored
# to the scene's measured scale: what `anchored_ds` runs, beside the street-trained one
RGBD_ALLKINDS = "rgbd-shg-sidenet-allkinds"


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
    FusionMode("anchored_ds", "rgbd_ds with RGBD-SHG-SIDENet trained on streets, rooms and ETH3D "
               "(rgbd-shg-sidenet-allkinds), whose disparity inputs are divided by the scene's measured scale and "
               "its answer multiplied back, so a scene of 2 px and one of 100 px are the same problem to it.",
               "none (ours: RGBD-SHG-SIDENet(MT) + DS, anchored to the measured scale)",
               (MT_TW_SMNET, RGBD_ALLKINDS), (RGBD_ALLKINDS,)),
    FusionMode("shg", "SHG-Fusion of the rgbd estimate and the stereo estimate.",
               "RGBD-SHG-SIDENet(MT) + MT-TW-SMNet + SHG, Table VI",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
    FusionMode("full", "shg, then decision selection with the stereo estimate where it is measured (as "
               "in ds): the paper's best pipeline.", "MT-TW Fusion: + SHG + DS, Table VI",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
    FusionMode("auto", "The default: full in a street scene (the ground plane in the tele FOV's bottom rows "
               "reaches its horizon inside the picture) whose measured disparity scale the street networks were "
               "trained on; anchored_ds in a scene whose measured disparities are small (under 4 px at the "
               "networks' working width: a small baseline or a far scene, as on a phone), when its network is "
               "loaded; prop in every other scene (rooms, close-ups), where the learned answers do worse than "
               "the classical completion in cross-validation. The answer names the mode that ran.",
               "none (ours: MT-TW Fusion on streets, anchored RGBD at small scales, prop elsewhere)",
               (MT_TW_SMNET, RGBD_SIDENET, SHG_FUSION), (RGBD_SIDENET, SHG_FUSION)),
)}
