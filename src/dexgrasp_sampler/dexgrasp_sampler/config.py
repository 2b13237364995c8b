"""Typed configs of MultiHandDiffuser: network, diffusion, training; the Table 1 ablations are data here.

Every ablation of the paper's Table 1 is a :class:`ModelConfig` of the same network (``ABLATIONS``):

============== ======================================================================================
name           conditions
============== ======================================================================================
baseline       time + object only (SceneDiffuser-like); trained on one hand (one model per hand)
handclass      time + object + mask + hand class
pc             time + object + mask + hand cloud without finger labels
pc+handclass   time + object + mask + hand class + hand cloud without finger labels
fullset        time + object + mask + hand class + hand cloud with finger labels (the paper's model)
============== ======================================================================================
"""
from dataclasses import asdict, dataclass, field, fields, replace

# The values of a hold-mask model's object channel (ModelConfig.use_hold_mask): hold near these points,
# keep away from these, or no region (the plain sampler's question).
HOLD, KEEP_AWAY, ANY = 1.0, -1.0, 0.0


@dataclass(frozen=True)
class ModelConfig:
    """The denoiser network: widths, point-cloud encoders and which conditions it sees."""

    width: int = 128                  # feature width of pose, object and hand tokens
    n_layers: int = 2                 # blocks of (cross-attn object, cross-attn hand, MLP)
    n_heads: int = 4
    object_points: int = 512          # object cloud size fed to the object PointNet++ (FPS)
    object_centroids: int = 32        # set-abstraction centroids = object tokens
    object_neighbours: int = 16
    hand_points: int = 64             # fixed FPS subset of the hand surface, posed by FK at every step
    hand_centroids: int = 16          # set-abstraction centroids = hand tokens
    hand_neighbours: int = 8
    hand_mlp_hidden: tuple = (64,)    # hidden widths of the hand set-abstraction MLP (run at every step)
    point_scale_m: float = 0.15       # point coordinates are divided by this before the encoders
    use_mask: bool = True
    use_class: bool = True
    use_hand_cloud: bool = True
    use_finger_labels: bool = True
    # a fourth object channel, the hold region (dataset.hold_masks): HOLD on the points the hand should
    # stay near, KEEP_AWAY on the others; ANY everywhere asks for any grasp. Not a Table 1 ablation.
    use_hold_mask: bool = False


@dataclass(frozen=True)
class DiffusionConfig:
    """DDPM noise schedule (the network predicts the noise)."""

    n_steps: int = 100                # T: 100, 500 or 1000
    schedule: str = 'cosine'          # 'cosine' (Nichol & Dhariwal) or 'linear'
    beta_start: float = 1e-4          # linear schedule only, for T = 1000; rescaled by 1000 / T
    beta_end: float = 0.02
    clip_sample: float = 1.0          # the x0 estimate is clipped to [-c, c] in the normalized space

    def __post_init__(self):
        """Refuse schedules that cannot work."""
        if self.n_steps < 2:
            raise ValueError(f'diffusion n_steps is {self.n_steps}; need at least 2')
        if self.schedule not in ('cosine', 'linear'):
            raise ValueError(f"diffusion schedule {self.schedule!r}; expected 'cosine' or 'linear'")


@dataclass(frozen=True)
class TrainConfig:
    """Training loop (paper: Adam, lr 1e-4, batch 64, 2000 epochs on a GPU)."""

    data_root: str = 'src/dexgrasp_dataset/data'
    # further dataset roots trained on with data_root (harvest_grasps writes one); same objects filter
    extra_data_roots: tuple = ()
    # issue 26: every grasp also seen through this many depth-camera views of its object (a robot's one
    # camera sees one side); 0: full clouds only, as the paper
    single_view_copies: int = 0
    hands: tuple = ()                 # empty: all hands in the data
    objects: tuple = ()               # empty: the MultiDex training split
    include_unvalidated: bool = False  # development only: unvalidated shards (recorded in the checkpoint)
    raw_unfiltered: bool = False      # development only: also grasps that failed the geometric pre-filter
    lr: float = 1e-4
    batch_size: int = 64
    n_iterations: int = 2000
    ema_decay: float = 0.999
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 25
    object_cloud_seed: int = 0
    init_from: str = ''               # warm start: weights and normalizer of this checkpoint, fresh optimizer
    # hold-mask models (ModelConfig.use_hold_mask): this share of a batch sees a hold region (the object
    # points within a radius drawn from hold_radius_m of the posed hand), the rest an empty one
    hold_mask_share: float = 0.8
    hold_radius_m: tuple = (0.005, 0.04)
    hold_lr: float = 2e-3             # the region embedding's learning rate (new weights on a trained net)


@dataclass(frozen=True)
class SamplerConfig:
    """Everything a checkpoint stores about the model: which ablation, network and schedule."""

    ablation: str = 'fullset'
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        """Return plain data (for checkpoints and JSON)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> 'SamplerConfig':
        """Rebuild a config written by ``to_dict``; unknown keys are an error."""
        def build(kind, values):
            values = dict(_legacy_defaults(kind, values), **values)
            known = {f.name for f in fields(kind)}
            unknown = sorted(set(values) - known)
            if unknown:
                raise ValueError(f'{kind.__name__}: unknown keys {unknown}')
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
            return kind(**values)
        return cls(ablation=data['ablation'], model=build(ModelConfig, data['model']),
                   diffusion=build(DiffusionConfig, data['diffusion']),
                   train=build(TrainConfig, data['train']))


def _legacy_defaults(kind, values: dict) -> dict:
    """Values of keys that older checkpoints lack, chosen so that they rebuild the network they were."""
    if kind is ModelConfig and 'hand_mlp_hidden' not in values:
        return {'hand_mlp_hidden': (values.get('width', ModelConfig.width),) * 2}    # before: (W, W)
    return {}


_ABLATION_FLAGS = {
    'baseline': dict(use_mask=False, use_class=False, use_hand_cloud=False, use_finger_labels=False),
    'handclass': dict(use_mask=True, use_class=True, use_hand_cloud=False, use_finger_labels=False),
    'pc': dict(use_mask=True, use_class=False, use_hand_cloud=True, use_finger_labels=False),
    'pc+handclass': dict(use_mask=True, use_class=True, use_hand_cloud=True, use_finger_labels=False),
    'fullset': dict(use_mask=True, use_class=True, use_hand_cloud=True, use_finger_labels=True),
}
ABLATIONS = tuple(_ABLATION_FLAGS)


def ablation_config(name: str, model: ModelConfig | None = None, diffusion: DiffusionConfig | None = None,
                    train: TrainConfig | None = None) -> SamplerConfig:
    """Return the SamplerConfig of one Table 1 ablation (``baseline`` needs exactly one hand)."""
    if name not in _ABLATION_FLAGS:
        raise ValueError(f'unknown ablation {name!r}; expected one of {list(ABLATIONS)}')
    model = replace(model or ModelConfig(), **_ABLATION_FLAGS[name])
    train = train or TrainConfig()
    if name == 'baseline' and len(train.hands) != 1:
        raise ValueError(f'baseline is one model per hand; train.hands is {list(train.hands)}, name one hand')
    return SamplerConfig(ablation=name, model=model, diffusion=diffusion or DiffusionConfig(), train=train)
