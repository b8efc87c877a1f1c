"""Evaluation of dances: beat alignment, motion-feature distributions, physical plausibility.

Pure numpy/scipy metric modules (no heavy imports at ``import robodance.eval`` time):

* :mod:`robodance.eval.smpl` - canonical 19-joint skeleton -> SMPL-24 (y-up) map, resampling
* :mod:`robodance.eval.features` - kinetic (72-d) and geometric (32-d) features (AIST++/Bailando)
* :mod:`robodance.eval.beats` - BAS (Bailando and FACT conventions), Beat Hit Rate (seed 000 eq. 13)
* :mod:`robodance.eval.distribution` - FID, Diversity (Div_k/Div_g and seed 000's), Multimodality
* :mod:`robodance.eval.ssim` - SSIM of front/side skeleton projections (seed 002 eq. 18)
* :mod:`robodance.eval.physics` - PFC (EDGE) and foot-skating ratio (LODGE)

Definitions and quirks: ``reference/dance-metrics.md``; ``legacy=True`` reproduces
the public code's quirks and is the default.
"""
