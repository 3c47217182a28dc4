"""The paper's experiments as named runs `<variant>_<loss>` (Sec. 4.3 and 4.5).

variants
- `wganvo`: WGAN-GP pretraining for the fold (pretrain stage), then pose regression on the
  critic's trunk and pose head (paper: 10k + 40k iterations);
- `only_vo`: the same critic trained for the pose alone, from scratch, no adversarial training
  (paper: 50k iterations);
- `simultaneous`: adversarial and pose losses in the same step, from scratch (paper: 50k).
losses
- `L_beta`: ||t - t_hat|| + beta ||q - q_hat|| (eq. 1-3);
- `L_p`: reprojection of triangulated points (eq. 7-9).
The paper's tables need wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta and wganvo_L_p.

This is the one place that knows how a run's name is built and read (the config validates
`runs` with it, training picks its kind of run by it, MLflow tags carry its parts). "Variant" means
these three training schemes and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

from wganvo.errors import ConfigError

VARIANTS: tuple[str, ...] = ("wganvo", "only_vo", "simultaneous")
LOSSES: tuple[str, ...] = ("L_beta", "L_p")


@dataclass(frozen=True)
class RunSpec:
    variant: str
    loss: str

    @property
    def name(self) -> str:
        return f"{self.variant}_{self.loss}"

    @property
    def needs_pretrain(self) -> bool:
        return self.variant == "wganvo"

    @property
    def adversarial(self) -> bool:
        return self.variant == "simultaneous"

    @property
    def needs_points(self) -> bool:
        return self.loss == "L_p"


def parse_run(name: str, where: str = "runs") -> RunSpec:
    """'wganvo_L_beta' -> RunSpec('wganvo', 'L_beta'); a one-line ConfigError for anything else."""
    for loss in LOSSES:
        suffix = "_" + loss
        if name.endswith(suffix):
            variant = name[: -len(suffix)]
            if variant not in VARIANTS:
                raise ConfigError(
                    f"{where}: unknown variant {variant!r} in run {name!r} (expected one of {', '.join(VARIANTS)})"
                )
            return RunSpec(variant, loss)
    raise ConfigError(
        f"{where}: unknown loss in run {name!r} (expected <variant>_<loss> with loss one of {', '.join(LOSSES)})"
    )
