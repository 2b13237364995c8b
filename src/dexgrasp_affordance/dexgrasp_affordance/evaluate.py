"""Evaluate a checkpoint with OpenAD's metrics and write a Markdown report with pictures.

Usage::

    evaluate_affordance --checkpoint src/dexgrasp_affordance/checkpoints/openad_minilm.pt \
        --out src/dexgrasp_affordance/reports

Sets: held-out procedural objects (seeds disjoint from training), held-out ContactDB meshes and
held-out YCB scans (never trained on), each as full shapes and as single-view partial clouds; the real
training meshes are reported too, for reference. Label sets: the 19 training labels, and OpenAD's unseen
synonyms in their place (ground truth unchanged). Metrics: mIoU over labels present, overall accuracy, mean
class accuracy; plus a binary IoU per free-text phrase against the label it names.
"""
import argparse
import time
from pathlib import Path

import numpy as np

from .checkpoint import default_checkpoint, load_checkpoint
from .data.dataset import procedural_set, real_set
from .labels import LABEL_PHRASINGS, nearest_labels, PHRASES, SEEN_LABELS, UNSEEN_SYNONYMS, TextEncoder, \
    label_to_text
from .metrics import confusion, scores_from_confusion
from .segmenter import DEFAULT_ROTATIONS, relative_scores
from .train import predict_set


def evaluation_sets(config, num_points: int, real_variants: int, procedural_count: int,
                    normals: bool = False) -> dict:
    """Return {name: CloudSet} for every (source, view) pair of the report (with estimated normals)."""
    procedural = procedural_set(config.data, 'eval', procedural_count, num_points, normals=normals)
    real_eval = real_set(config.data, config.data.real_eval, real_variants, num_points, 'eval',
                         normals=normals)
    real_train = real_set(config.data, config.data.real_train, max(2, real_variants // 2), num_points, 'eval',
                          normals=normals)
    ycb_eval = real_set(config.data, config.data.ycb_eval, real_variants, num_points, 'eval', normals=normals)
    sources = [('procedural (held-out)', procedural), ('ContactDB (held-out)', real_eval),
               ('YCB (held-out)', ycb_eval), ('ContactDB (training meshes)', real_train)]
    if config.data.ycb_train:
        sources.append(('YCB (training meshes)', real_set(config.data, config.data.ycb_train,
                                                          max(2, real_variants // 4), num_points, 'eval',
                                                          normals=normals)))
    sets = {}
    for source, clouds in sources:
        for view, partial in (('full', False), ('partial', True)):
            sets[(source, view)] = clouds.subset(clouds.partial == partial)
    return sets


def score_set(model, clouds, embeddings, device) -> tuple:
    """Return (SegmentationScores, predictions) of one set under one label set."""
    predicted = predict_set(model, clouds, embeddings, device)
    matrix = confusion(predicted, clouds.labels, len(SEEN_LABELS))
    return scores_from_confusion(matrix, SEEN_LABELS), predicted


def synonym_slots(encoder) -> list:
    """Return the training label each unseen synonym lands on in the node's default ``nearest`` mode.

    The nearest label over the label texts and their training phrasings (``LABEL_PHRASINGS``); the
    synonyms themselves are in neither.
    """
    texts = [(label, label_to_text(label)) for label in SEEN_LABELS]
    texts += [(label, text) for label, phrasings in LABEL_PHRASINGS.items() for text in phrasings]
    vectors = encoder.encode([text for _, text in texts])
    owners = [label for label, _ in texts]
    return [nearest_labels(encoder.encode([synonym])[0], vectors, owners, top_k=1).best_label
            for synonym in UNSEEN_SYNONYMS]


def nearest_mode_miou(predicted_seen: np.ndarray, truth: np.ndarray, slots: list) -> float:
    """Return the synonyms' mIoU in nearest mode: synonym i's region is where its slot label wins."""
    ious = []
    for i, slot in enumerate(slots):
        target = truth == i
        if not target.any():
            continue
        region = predicted_seen == SEEN_LABELS.index(slot)
        ious.append(_binary_iou(region, target))
    return float(np.mean(ious)) if ious else 0.0


def _binary_iou(region: np.ndarray, truth: np.ndarray) -> float:
    return 100.0 * float((region & truth).sum() / max((region | truth).sum(), 1))


def phrase_scores(model, clouds, encoder, device, threshold: float) -> dict:
    """Binary IoU of each phrase's region (slot of its nearest label) with its target label."""
    import torch
    label_embeddings = encoder.encode(SEEN_LABELS)
    results = {}
    for phrase, target in PHRASES.items():
        target_index = SEEN_LABELS.index(target)
        has_target = (clouds.labels == target_index).any(axis=1)
        if not has_target.any():
            continue
        subset = clouds.subset(has_target)
        phrase_embedding = encoder.encode([phrase])[0]
        slot = int(np.argmax(label_embeddings @ phrase_embedding))
        texts = [label_to_text(label) for label in SEEN_LABELS]
        texts[slot] = phrase
        embeddings = torch.as_tensor(encoder.encode(texts), device=device)
        with torch.no_grad():
            xyz = torch.as_tensor(subset.inputs(normals=model.config.normals), device=device)
            probabilities = torch.softmax(model(xyz, embeddings), dim=-1)
        probabilities = probabilities.cpu().numpy()
        truth = subset.labels == target_index
        with torch.no_grad():
            nearest = model(xyz, torch.as_tensor(label_embeddings, device=device)).argmax(-1).cpu().numpy()
        results[phrase] = {'target': target, 'slot': SEEN_LABELS[slot], 'clouds': int(len(subset)),
                           'iou_nearest': _binary_iou(nearest == slot, truth),
                           'iou_argmax': _binary_iou(probabilities.argmax(-1) == slot, truth),
                           'iou_threshold': _binary_iou(relative_scores(probabilities, slot) >= threshold,
                                                        truth)}
    return results


def _plot_per_class(per_class: dict, path: Path):
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    names = [label for label in SEEN_LABELS if label in per_class['seen']]
    x = np.arange(len(names))
    figure, axis = plt.subplots(figsize=(12, 4))
    axis.bar(x - 0.2, [per_class['seen'][n] for n in names], 0.4, label='training labels')
    axis.bar(x + 0.2, [per_class['unseen'].get(n, 0.0) for n in names], 0.4, label='unseen synonyms')
    axis.set_xticks(x, [f'{n}\n({UNSEEN_SYNONYMS[SEEN_LABELS.index(n)]})' for n in names], fontsize=7)
    axis.set_ylabel('IoU (%)')
    axis.set_title('Per-label IoU, held-out procedural objects (full + partial)')
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


def _example_heatmaps(checkpoint: Path, device: str, path: Path, rotations: int = 1):
    """Heat maps of held-out ContactDB objects for a few texts, seen and unseen."""
    from .data.real import sample_real
    from .plotting import save_heatmap_grid
    from .segmenter import AffordanceSegmenter
    segmenter = AffordanceSegmenter(checkpoint, device=device, rotations=rotations)
    rows = []
    for name, text, mode in (('knife', 'cut', 'nearest'), ('knife', 'slice', 'open'),
                             ('knife', 'hold it by the handle', 'nearest'),
                             ('water_bottle', 'openable', 'nearest'),
                             ('water_bottle', 'pour', 'open'), ('door_knob', 'unlock', 'open'),
                             ('mug', 'hand it over', 'nearest'), ('mug', 'contain', 'nearest')):
        points, _ = sample_real(name, 3000, np.random.default_rng(0))
        result = segmenter.segment(points, text, text_mode=mode)
        rows.append((points, result.scores,
                     f'contactdb+{name}: "{text}" (text_mode {mode}, slot {result.match.best_label}, '
                     f'sim {result.match.best_similarity:.2f})'))
    save_heatmap_grid(rows, path)


def table_rows(model, sets: dict, embeddings: dict, slots: list, device: str) -> list:
    """One row per (objects, view, vocabulary): training labels, synonyms (open), synonyms (nearest)."""
    rows = []
    for (source, view), clouds in sets.items():
        seen_prediction = None
        for vocabulary, label_embeddings in embeddings.items():
            scores, predicted = score_set(model, clouds, label_embeddings, device)
            seen_prediction = predicted if vocabulary == 'seen' else seen_prediction
            rows.append({'objects': source, 'view': view, 'labels': vocabulary, 'clouds': len(clouds),
                         'miou': scores.miou, 'acc': scores.accuracy, 'macc': scores.mean_class_accuracy,
                         'classes': scores.classes_present})
        rows.append({'objects': source, 'view': view, 'labels': 'unseen, nearest', 'clouds': len(clouds),
                     'miou': nearest_mode_miou(seen_prediction, clouds.labels, slots), 'acc': float('nan'),
                     'macc': float('nan'), 'classes': rows[-1]['classes']})
    return rows


def run_evaluation(checkpoint: Path, out: Path, device: str = 'cpu', real_variants: int = 10,
                   procedural_count: int | None = None, threshold: float = 0.5,
                   pictures: bool = True, baseline: Path | None = None,
                   rotations: int = DEFAULT_ROTATIONS) -> dict:
    """Evaluate and write ``out/evaluation.md`` (+ PNGs); return the numbers.

    ``baseline``: another checkpoint scored on the very same clouds, shown beside (the shipped one before;
    always the bare network). ``rotations``: the checkpoint averaged over that many rotations of each cloud.
    """
    started = time.time()
    model, config, labels, cache, payload = load_checkpoint(checkpoint, device, rotations)
    encoder = TextEncoder(cache=cache)
    embeddings = {'seen': encoder.encode(SEEN_LABELS), 'unseen': encoder.encode(UNSEEN_SYNONYMS)}
    slots = synonym_slots(encoder)
    count = procedural_count or config.data.procedural_eval
    baseline_model = load_checkpoint(baseline, device)[0] if baseline is not None else None
    # One set of clouds for both checkpoints; with normals if either reads them (an xyz network ignores them).
    normals = config.model.normals or (baseline_model is not None and baseline_model.config.normals)
    sets = evaluation_sets(config, config.model.num_points, real_variants, count, normals)
    rows, per_class = table_rows(model, sets, embeddings, slots, device), {}
    if baseline_model is not None:
        for row, old in zip(rows, table_rows(baseline_model, sets, embeddings, slots, device)):
            row['baseline_miou'] = old['miou']
    procedural_all = [sets[('procedural (held-out)', v)] for v in ('full', 'partial')]
    from .data.dataset import concatenate
    procedural_all = concatenate(procedural_all)
    for vocabulary, label_embeddings in embeddings.items():
        per_class[vocabulary] = score_set(model, procedural_all, label_embeddings, device)[0].per_class_iou
    phrases = phrase_scores(model, procedural_all, encoder, device, threshold)
    out.mkdir(parents=True, exist_ok=True)
    if pictures:
        _plot_per_class(per_class, out / 'per_label_iou.png')
        _example_heatmaps(checkpoint, device, out / 'heatmaps_contactdb.png', rotations)
    report = _markdown(checkpoint, payload, config, rows, per_class, phrases, time.time() - started, pictures,
                       threshold, baseline, slots, rotations)
    (out / 'evaluation.md').write_text(report)
    return {'rows': rows, 'per_class': per_class, 'phrases': phrases}


def _markdown(checkpoint, payload, config, rows, per_class, phrases, seconds, pictures, threshold,
              baseline=None, slots=(), rotations: int = 1) -> str:
    before = f'`{Path(baseline).name}` (before) | ' if baseline else ''
    ensemble = f', averaged over {rotations} rotations of each cloud' if rotations > 1 else ''
    lines = ['# Affordance segmentation: evaluation', '',
             f'Checkpoint `{Path(checkpoint).name}`{ensemble} (step {payload.get("step", "?")}, '
             f'{config.model.num_points} points, width {config.model.width}); '
             f'held-out ContactDB objects: {", ".join(config.data.real_eval)}; '
             f'held-out YCB objects: {", ".join(config.data.ycb_eval)}; '
             f'training meshes: {", ".join(config.data.real_train + config.data.ycb_train)}. '
             'Metrics in percent, averaged over the labels present in each set; clouds randomly rotated '
             '(SO(3)) and normalized to the unit sphere. Regenerate with `evaluate_affordance`. '
             'Labels: `seen` the training labels; `unseen` OpenAD\'s synonyms in their place (open '
             'vocabulary: the synonym\'s own embedding competes); `unseen, nearest` the synonym takes the '
             'training label nearest to it over the label texts and their training phrasings (the node\'s '
             'default text_mode), its region is where that label wins.', '',
             f'| objects | view | labels | clouds | labels present | {before}mIoU | Acc | mAcc |',
             f'|---|---|---|---:|---:|{"---:|" if baseline else ""}---:|---:|---:|']
    for row in rows:
        old = f'{row["baseline_miou"]:.1f} | ' if baseline else ''
        lines.append(f'| {row["objects"]} | {row["view"]} | {row["labels"]} | {row["clouds"]} '
                     f'| {row["classes"]} '
                     f'| {old}{row["miou"]:.1f} | {row["acc"]:.1f} | {row["macc"]:.1f} |')
    if slots:
        mapping = ', '.join(f'{s} -> {slot}' for s, slot in zip(UNSEEN_SYNONYMS, slots) if s != 'none')
        lines += ['', f'Nearest-mode slots of the synonyms: {mapping}.']
    lines += ['', '## Per-label IoU, held-out procedural objects (full + partial)', '',
              '| label | IoU | unseen synonym | IoU |', '|---|---:|---|---:|']
    for label in SEEN_LABELS:
        if label in per_class['seen']:
            synonym = UNSEEN_SYNONYMS[SEEN_LABELS.index(label)]
            lines.append(f'| {label} | {per_class["seen"][label]:.1f} | {synonym} | '
                         f'{per_class["unseen"].get(label, 0.0):.1f} |')
    lines += ['', '## Free-text phrases (held-out procedural clouds that have the target label)', '',
              'Columns 5-6: the phrase\'s own embedding in the slot of its nearest label (text_mode open); '
              'column 7: the nearest label itself (text_mode nearest, the node default).', '',
              f'| phrase | target label | slot taken | clouds | IoU (arg-max) '
              f'| IoU (node score >= {threshold}) | IoU, text_mode nearest |',
              '|---|---|---|---:|---:|---:|---:|']
    for phrase, result in phrases.items():
        lines.append(f'| "{phrase}" | {result["target"]} | {result["slot"]} | {result["clouds"]} '
                     f'| {result["iou_argmax"]:.1f} | {result["iou_threshold"]:.1f} '
                     f'| {result["iou_nearest"]:.1f} |')
    if pictures:
        lines += ['', '![per-label IoU](per_label_iou.png)', '',
                  '![ContactDB heat maps](heatmaps_contactdb.png)']
    lines += ['', f'Evaluation took {seconds:.0f} s on the CPU.', '']
    return '\n'.join(lines)


def main(argv=None):
    """Entry point of ``evaluate_affordance``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped checkpoint')
    parser.add_argument('--out', type=Path, default=Path('src/dexgrasp_affordance/reports'))
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--real-variants', type=int, default=10, help='rotations/views per held-out mesh')
    parser.add_argument('--procedural', type=int, default=None, help='held-out procedural objects')
    parser.add_argument('--no-pictures', action='store_true')
    parser.add_argument('--baseline', type=Path, default=None,
                        help='another checkpoint scored on the same clouds (its mIoU shown beside)')
    parser.add_argument('--rotations', type=int, default=DEFAULT_ROTATIONS,
                        help='average the checkpoint over this many rotations of each cloud, as the '
                             f'node does (default {DEFAULT_ROTATIONS}; 1: the bare network)')
    args = parser.parse_args(argv)
    result = run_evaluation(args.checkpoint or default_checkpoint(), args.out, args.device,
                            args.real_variants,
                            args.procedural, pictures=not args.no_pictures, baseline=args.baseline,
                            rotations=args.rotations)
    for row in result['rows']:
        print(f'{row["objects"]:28s} {row["view"]:8s} {row["labels"]:7s} mIoU {row["miou"]:5.1f} '
              f'Acc {row["acc"]:5.1f} mAcc {row["macc"]:5.1f}')
    print(f'report: {args.out / "evaluation.md"}')


if __name__ == '__main__':
    main()
