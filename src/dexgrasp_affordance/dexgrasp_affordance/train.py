"""Train the OpenAD-style affordance network on procedural and rule-labelled real objects.

Usage::

    train_affordance --run out/affordance/run --iterations 3000 --learning-rate 3e-3 --max-minutes 40 \
        --ship src/dexgrasp_affordance/checkpoints/openad_minilm.pt

Progress goes to stdout and ``RUN/log.jsonl``; ``RUN/last.pt`` (weights, EMA, optimizer, step) is
rewritten atomically every ``--checkpoint-every`` steps and ``--resume`` continues from it;
``RUN/curves.png`` shows loss and held-out mIoU. The shipped file holds the EMA weights only.
"""
import argparse
import copy
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from .checkpoint import save_checkpoint
from .config import TrainConfig, YCB_TRAINING_SCANS
from .data.dataset import AugmentedLoader, CloudSet, procedural_set, training_set
from .labels import LABEL_PHRASINGS, PHRASES, SEEN_LABELS, UNSEEN_SYNONYMS, TextEncoder
from .metrics import confusion, scores_from_confusion
from .model import OpenAD, affordance_loss, class_weights


def seed_everything(seed: int):
    """Seed numpy and torch (the data sets carry their own seeds)."""
    np.random.seed(seed)
    torch.manual_seed(seed)


@torch.no_grad()
def predict_set(model: OpenAD, clouds: CloudSet, label_embeddings: np.ndarray, device: str,
                batch_size: int = 32) -> np.ndarray:
    """Return (M, N) arg-max label indices of every cloud in ``clouds``."""
    model.eval()
    embeddings = torch.as_tensor(label_embeddings, device=device)
    predictions = []
    for start in range(0, len(clouds), batch_size):
        xyz = torch.as_tensor(clouds.inputs(slice(start, start + batch_size), model.config.normals),
                              device=device)
        predictions.append(model(xyz, embeddings).argmax(dim=-1).cpu().numpy())
    return np.concatenate(predictions)


def evaluate_miou(model, clouds: CloudSet, label_embeddings, device) -> float:
    """Return the mIoU (percent) of ``model`` on ``clouds``."""
    predicted = predict_set(model, clouds, label_embeddings, device)
    matrix = confusion(predicted, clouds.labels, len(SEEN_LABELS))
    return scores_from_confusion(matrix, SEEN_LABELS).miou


def _update_ema(ema: OpenAD, model: OpenAD, decay: float):
    with torch.no_grad():
        for ema_value, value in zip(ema.state_dict().values(), model.state_dict().values()):
            if ema_value.is_floating_point():
                ema_value.mul_(decay).add_(value.detach(), alpha=1.0 - decay)
            else:  # BatchNorm's step counter
                ema_value.copy_(value)


def _learning_rate(config: TrainConfig, step: int, minutes: float = 0.0) -> float:
    """Linear warm-up, then cosine decay to 5 %; with a time budget the decay follows the clock too."""
    warmup = min(200, config.iterations // 10 + 1)
    if step < warmup:
        return config.learning_rate * (step + 1) / warmup
    progress = (step - warmup) / max(config.iterations - warmup, 1)
    if config.max_minutes:
        progress = max(progress, minutes / config.max_minutes)
    return config.learning_rate * (0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0))))


def phrased_embeddings(phrasings: list, embeddings: torch.Tensor, probability: float,
                       rng: np.random.Generator) -> torch.Tensor:
    """Return one step's label embeddings: each slot swapped, with ``probability``, for a phrasing."""
    if probability <= 0.0:
        return embeddings
    rows = list(embeddings)
    for i, options in enumerate(phrasings):
        if options is not None and rng.random() < probability:
            rows[i] = options[int(rng.integers(len(options)))]
    return torch.stack(rows)


def _initialize_from(model: OpenAD, ema: OpenAD, config: TrainConfig, path: Path):
    """Start from a trained checkpoint's EMA weights; the optimizer starts fresh.

    The network must be the same, except that this run may add normals to an xyz-only network: their
    input weights start at zero, so the first step computes exactly what the trained network did.
    """
    from dataclasses import replace
    from .checkpoint import load_checkpoint
    trained, trained_config, labels, _, _ = load_checkpoint(path, 'cpu')
    widening = not trained_config.model.normals and config.model.normals
    if replace(trained_config.model, normals=config.model.normals) != config.model \
            or list(labels) != list(SEEN_LABELS):
        raise SystemExit(f'--init-from {path}: its network {trained_config.model} or labels differ from '
                         'this run')
    state = widened_state(trained.state_dict(), model.state_dict()) if widening else trained.state_dict()
    model.load_state_dict(state)
    ema.load_state_dict(state)
    print(f'initialized from {path}' + (' (normal inputs added, zero-initialized)' if widening else ''),
          flush=True)


def widened_state(trained: dict, target: dict) -> dict:
    """Return ``trained`` with every weight that has fewer input columns than ``target``'s zero-padded.

    New input channels are appended after the old ones (the normals after xyz), so the old columns
    keep their place.
    """
    state = {}
    for name, value in trained.items():
        wanted = target[name]
        if value.shape != wanted.shape:
            padded = torch.zeros_like(wanted)
            padded[:, :value.shape[1]] = value
            value = padded
        state[name] = value
    return state


def plot_curves(history: list, path: Path):
    """Draw training loss and held-out mIoU against the step."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    steps = [h['step'] for h in history if 'loss' in h]
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    left.plot(steps, [h['loss'] for h in history if 'loss' in h], lw=0.8)
    left.set_xlabel('step')
    left.set_ylabel('class-weighted NLL (mean of last 20 steps)')
    left.set_yscale('log')
    evals = [h for h in history if 'val_miou' in h]
    right.plot([h['step'] for h in evals], [h['val_miou'] for h in evals], 'o-')
    right.set_xlabel('step')
    right.set_ylabel('held-out procedural mIoU (%), EMA weights')
    right.grid(True)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


def text_cache_for_checkpoint(encoder: TextEncoder) -> dict:
    """Embed every label, synonym and phrase the evaluation uses, so a checkpoint carries them."""
    from .tasks import TaskResolver
    phrasings = [text for texts in LABEL_PHRASINGS.values() for text in texts]
    encoder.encode(list(SEEN_LABELS) + list(UNSEEN_SYNONYMS) + list(PHRASES) + phrasings)
    TaskResolver(encoder)  # its phrasings, so a node never loads the transformer for a known task
    return encoder.cache()


def _datasets(config: TrainConfig, run: Path) -> tuple:
    cache = run / 'dataset.npz'
    train = CloudSet.load(cache) if cache.is_file() else None
    if train is None or (train.normals is not None) != config.model.normals:
        started = time.time()
        train = training_set(config.data, config.model.num_points, normals=config.model.normals)
        train.save(cache)
        print(f'built {len(train)} training clouds in {time.time() - started:.0f} s -> {cache}', flush=True)
    val_config = copy.deepcopy(config.data)
    val_config.seed = config.data.seed + 1000  # disjoint from the evaluation command's objects
    val = procedural_set(val_config, 'eval', max(4, config.data.procedural_eval // 4),
                         config.model.num_points, views=('partial',), normals=config.model.normals)
    return train, val


def train(config: TrainConfig, run: Path, resume: bool = False, ship: Path | None = None,
          log_every: int = 20, encoder: TextEncoder | None = None) -> dict:
    """Run (or resume) training; return the final history entry."""
    run.mkdir(parents=True, exist_ok=True)
    seed_everything(config.seed)
    encoder = encoder or TextEncoder()
    text_cache = text_cache_for_checkpoint(encoder)
    label_embeddings = encoder.encode(SEEN_LABELS)
    train_set, val_set = _datasets(config, run)
    device = config.device
    model = OpenAD(config.model).to(device)
    ema = copy.deepcopy(model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    step, history = 0, []
    last = run / 'last.pt'
    if config.init_from and not (resume and last.is_file()):
        _initialize_from(model, ema, config, Path(config.init_from))
    if resume and last.is_file():
        state = torch.load(last, map_location=device, weights_only=False)
        model.load_state_dict(state['train_model_state'])
        ema.load_state_dict(state['model_state'])
        optimizer.load_state_dict(state['optimizer_state'])
        step, history = state['step'], state['history']
        print(f'resumed from {last} at step {step}', flush=True)
    weights = class_weights(train_set.label_counts()).to(device)
    loader = iter(AugmentedLoader(train_set, config.batch_size, seed=config.seed + step,
                                  rotate=config.data.random_rotation))
    embeddings = torch.as_tensor(label_embeddings, device=device)
    phrasings = [torch.as_tensor(encoder.encode(LABEL_PHRASINGS.get(label, ())), device=device)
                 if LABEL_PHRASINGS.get(label) else None for label in SEEN_LABELS]
    text_rng = np.random.default_rng([config.seed, step, 17])
    started, recent, first_step = time.time(), [], step
    # The clock carries over a resume, so --max-minutes is the budget of the whole run.
    minutes_before = next((h['minutes'] for h in reversed(history) if 'minutes' in h), 0.0)

    def checkpoint():
        save_checkpoint(last, ema, config, text_cache, extra={
            'train_model_state': model.state_dict(), 'optimizer_state': optimizer.state_dict(),
            'step': step, 'history': history})
        plot_curves(history, run / 'curves.png')

    while step < config.iterations:
        model.train()
        for group in optimizer.param_groups:
            group['lr'] = _learning_rate(config, step, (time.time() - started) / 60.0 + minutes_before)
        points, labels = next(loader)
        step_embeddings = phrased_embeddings(phrasings, embeddings, config.phrasing_probability, text_rng)
        loss = affordance_loss(model(points.to(device), step_embeddings), labels.to(device), weights)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()
        _update_ema(ema, model, config.ema_decay if step > 100 else 0.0)
        step += 1
        recent.append(loss.item())
        minutes = (time.time() - started) / 60.0 + minutes_before
        if step % log_every == 0 or step == config.iterations:
            entry = {'step': step, 'loss': float(np.mean(recent[-log_every:])),
                     'lr': optimizer.param_groups[0]['lr'],
                     'temperature': 1.0 / model.logit_scale.exp().item(), 'minutes': round(minutes, 2)}
            history.append(entry)
            rate = (step - first_step) / max(time.time() - started, 1e-6)
            print(json.dumps(entry) + f'  ({rate:.2f} it/s)', flush=True)
            with open(run / 'log.jsonl', 'a') as log:
                log.write(json.dumps(entry) + '\n')
        if step % config.eval_every == 0 or step == config.iterations:
            miou = evaluate_miou(ema, val_set, label_embeddings, device)
            history.append({'step': step, 'val_miou': miou})
            print(json.dumps(history[-1]), flush=True)
        out_of_time = config.max_minutes and minutes >= config.max_minutes
        if step % config.checkpoint_every == 0 or step == config.iterations or out_of_time:
            checkpoint()
            if ship:
                save_checkpoint(ship, ema, config, text_cache, extra={'step': step})
        if out_of_time:
            print(f'stopping at step {step}: --max-minutes {config.max_minutes} reached', flush=True)
            break
    return history[-1] if history else {}


def parse_args(argv=None):
    """Return the command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--run', type=Path, default=Path('out/affordance/run'), help='run folder')
    parser.add_argument('--resume', action='store_true', help='continue from RUN/last.pt')
    parser.add_argument('--ship', type=Path, help='also write the EMA checkpoint here at each checkpoint')
    parser.add_argument('--iterations', type=int, default=TrainConfig.iterations)
    parser.add_argument('--batch-size', type=int, default=TrainConfig.batch_size)
    parser.add_argument('--learning-rate', type=float, default=TrainConfig.learning_rate)
    parser.add_argument('--max-minutes', type=float, default=0.0)
    parser.add_argument('--checkpoint-every', type=int, default=TrainConfig.checkpoint_every)
    parser.add_argument('--eval-every', type=int, default=TrainConfig.eval_every)
    parser.add_argument('--procedural-train', type=int, default=None,
                        help='procedural training objects (default: the config)')
    parser.add_argument('--procedural-views', type=int, default=None,
                        help='training clouds per procedural object, each from its own viewpoint')
    parser.add_argument('--real-variants', type=int, default=None)
    parser.add_argument('--partial-fraction', type=float, default=None, help='share of single-view clouds')
    parser.add_argument('--ycb-train', nargs='*', default=None, metavar='SCAN',
                        help='rule-labelled YCB scans to train on (no names: config.YCB_TRAINING_SCANS)')
    parser.add_argument('--width', type=int, default=None, help='backbone channel multiplier')
    parser.add_argument('--normals', action='store_true',
                        help='estimated normals as input features (with --init-from an xyz-only checkpoint: '
                             'added, zero-initialized)')
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--phrasing-probability', type=float, default=0.0,
                        help='chance per step and label of training on one of its LABEL_PHRASINGS instead')
    parser.add_argument('--init-from', default='', help='start from this checkpoint\'s EMA weights')
    parser.add_argument('--threads', type=int, default=0, help='torch threads (0: torch default)')
    parser.add_argument('--seed', type=int, default=0)
    return parser.parse_args(argv)


def main(argv=None):
    """Entry point of ``train_affordance``."""
    args = parse_args(argv)
    config = TrainConfig(seed=args.seed, batch_size=args.batch_size, iterations=args.iterations,
                         learning_rate=args.learning_rate, checkpoint_every=args.checkpoint_every,
                         eval_every=args.eval_every, max_minutes=args.max_minutes, device=args.device,
                         phrasing_probability=args.phrasing_probability, init_from=args.init_from)
    config.data.seed = args.seed
    if args.procedural_train is not None:
        config.data.procedural_train = args.procedural_train
    if args.procedural_views is not None:
        config.data.procedural_views = args.procedural_views
    if args.real_variants is not None:
        config.data.real_variants = args.real_variants
    if args.partial_fraction is not None:
        config.data.partial_fraction = args.partial_fraction
    if args.ycb_train is not None:
        config.data.ycb_train = tuple(args.ycb_train) or YCB_TRAINING_SCANS
    if args.width is not None:
        config.model.width = args.width
    config.model.normals = args.normals
    if args.resume and (args.run / 'last.pt').is_file():
        saved = torch.load(args.run / 'last.pt', map_location='cpu', weights_only=False)['config']
        config = TrainConfig.from_dict(saved)
        config.iterations, config.max_minutes = args.iterations, args.max_minutes
    torch.set_num_threads(args.threads or max(1, torch.get_num_threads()))
    train(config, args.run, resume=args.resume, ship=args.ship)


if __name__ == '__main__':
    main()
