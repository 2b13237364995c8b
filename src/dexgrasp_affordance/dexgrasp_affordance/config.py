"""Typed configurations: data, model and training settings are data, kept in the checkpoint."""
from dataclasses import asdict, dataclass, field, fields

# Rule-labelled YCB scans (data.real.YCB_RULES) a training run may add (train_affordance --ycb-train); of
# the ten near-identical 065 cups, five. Tried, not shipped: the run with them lost 23 points of mIoU on the
# held-out ContactDB row (it calls the knife's handle `stab`, as on the fork's tines); README, "Tried".
YCB_TRAINING_SCANS = (
    'ycb+024_bowl', 'ycb+065-a_cups', 'ycb+065-c_cups', 'ycb+065-e_cups', 'ycb+065-g_cups', 'ycb+032_knife',
    'ycb+030_fork', 'ycb+037_scissors', 'ycb+048_hammer', 'ycb+033_spatula', 'ycb+043_phillips_screwdriver',
    'ycb+042_adjustable_wrench', 'ycb+021_bleach_cleanser', 'ycb+022_windex_bottle')


def _from_dict(cls, values: dict):
    """Build dataclass ``cls`` from ``values``, ignoring keys it does not know (older checkpoints)."""
    known = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in (values or {}).items() if k in known})


@dataclass
class ModelConfig:
    """PointNet++ backbone and text-alignment head."""

    num_points: int = 1024               # points the network sees per cloud
    sa1_centers: int = 256
    sa2_centers: int = 64
    neighbours: int = 16                 # kNN group size of both set-abstraction levels
    width: int = 32                      # channel multiplier of the backbone
    embedding_dim: int = 384             # MiniLM sentence-embedding size
    initial_temperature: float = 0.07    # OpenAD/CLIP start for the learned softmax temperature
    normals: bool = False                # per-point normals as input features (inner vs outer walls)

    @property
    def input_channels(self) -> int:
        """Return the channels of a point the network reads: xyz, and the normal when it uses them."""
        return 6 if self.normals else 3

    @classmethod
    def from_dict(cls, values: dict) -> 'ModelConfig':
        """Return a config from a checkpoint's dict."""
        return _from_dict(cls, values)


@dataclass
class DataConfig:
    """Which objects and views make up the training and held-out sets."""

    seed: int = 0
    procedural_train: int = 3000         # procedural objects in the training pool
    procedural_eval: int = 240           # held-out procedural objects (different seeds)
    procedural_views: int = 1            # training clouds of each procedural object, each its own viewpoint
    real_variants: int = 60              # augmented copies of each real training mesh
    partial_fraction: float = 0.5        # share of single-view (depth camera) clouds
    real_train: tuple = ('cup', 'bowl', 'pan', 'scissors', 'toothbrush', 'hammer', 'mug')
    real_eval: tuple = ('knife', 'water_bottle', 'door_knob', 'flashlight', 'toothpaste')
    # Rule-labelled YCB scans trained on (none by default; YCB_TRAINING_SCANS is the tried set), and the ones
    # kept out as a second real held-out set (never trained on; one cup of the ten).
    ycb_train: tuple = ()
    ycb_eval: tuple = ('ycb+025_mug', 'ycb+065-j_cups', 'ycb+031_spoon', 'ycb+044_flat_screwdriver',
                       'ycb+006_mustard_bottle')
    random_rotation: bool = True         # SO(3) augmentation: real clouds come in any frame

    @classmethod
    def from_dict(cls, values: dict) -> 'DataConfig':
        """Return a config from a checkpoint's dict."""
        config = _from_dict(cls, values)
        config.real_train = tuple(config.real_train)
        config.real_eval = tuple(config.real_eval)
        config.ycb_train = tuple(config.ycb_train)
        config.ycb_eval = tuple(config.ycb_eval)
        return config


@dataclass
class TrainConfig:
    """Optimisation settings of the training command."""

    seed: int = 0
    batch_size: int = 16
    iterations: int = 3000
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    ema_decay: float = 0.995
    checkpoint_every: int = 200
    eval_every: int = 500
    max_minutes: float = 0.0             # stop (after checkpointing) when the wall clock passes this; 0 = off
    phrasing_probability: float = 0.0    # chance per step and label that its slot gets a LABEL_PHRASINGS text
    init_from: str = ''                  # checkpoint whose EMA weights start the run (fine-tuning)
    device: str = 'cpu'
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)

    def to_dict(self) -> dict:
        """Return a plain dict (for the checkpoint)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> 'TrainConfig':
        """Return a config from a checkpoint's dict."""
        config = _from_dict(cls, values)
        config.model = ModelConfig.from_dict(values.get('model', {}))
        config.data = DataConfig.from_dict(values.get('data', {}))
        return config
