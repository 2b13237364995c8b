"""Task semantics: a free text ("pour", "hand it over") -> the parts to hold and the parts to keep free.

The vocabulary is data (``tasks.toml`` beside this file): each task names its hold and free affordance
labels and a few phrasings. A text resolves to the task with the most similar phrasing (MiniLM cosine;
an exact name or phrasing scores 1). A text that is closer to a single training label than to any task
becomes that label's own task (hold the label's region, the paper's semantics, nothing kept free). A text
that matches neither well enough is refused with the nearest candidates, never silently mapped.
"""
from dataclasses import dataclass, field
from pathlib import Path
import tomllib

import numpy as np

from .labels import NONE_LABEL, SEEN_LABELS, label_to_text

TASKS_FILE = Path(__file__).with_name('tasks.toml')
# Calibrated on the resolver's own phrasings and on everyday texts kept out of the table
# (HELD_OUT_TEXTS, REFUSED_TEXTS below; tests/affordance/test_tasks.py): held-out texts of a task score
# 0.55-0.9, unrelated texts and gibberish below 0.5.
DEFAULT_MIN_TASK_SIMILARITY = 0.5
DEFAULT_MIN_LABEL_SIMILARITY = 0.6
LABEL_TASK_PREFIX = 'label:'
# Hold and free regions are where a hold (free) label is the network's arg-max (score 1). A lower cut
# (0.5, the single-label default) floods the free region: the softmax is flat, so on the old network's
# mugs 0.5 marked 89 % of the outer wall free for "pour". Keeping free parts free is the selector's
# free margin's job, in space.
TASK_REGION_THRESHOLD = 0.99

# Everyday texts that are not phrasings in tasks.toml, with the task they mean: the resolver's
# held-out check (and the functional benchmark's paraphrase rows).
HELD_OUT_TEXTS = {
    'pour me some water': 'pour', 'pour the milk': 'pour', 'serve the tea': 'pour',
    'cut the cake': 'cut', 'slice the tomato': 'cut',
    'give it to the person': 'hand_over', 'hand the knife over': 'hand_over',
    'take off the cap': 'open', 'unscrew it': 'open',
    'press the switch': 'press', 'hit the button': 'press',
    'hold it by its handle': 'hold_by_handle', 'grip the handle': 'hold_by_handle',
    'pick the object up': 'pick_up', 'grab it': 'pick_up',
    'drink some coffee': 'drink', 'sip from it': 'drink',
    'hang it on the hook': 'hang',
}
# Texts that mean no grasping task: they must be refused.
REFUSED_TEXTS = ('asdf qwerty', 'the weather is nice today', 'seven', 'purple elephant dance',
                 'quantum chromodynamics')


class TaskRefused(ValueError):
    """A text that names no known task or affordance well enough; the message lists the nearest."""


@dataclass(frozen=True)
class Task:
    """One task: the labels whose parts the hand should hold and those it must leave free."""

    name: str
    hold: tuple
    free: tuple
    phrasings: tuple = ()
    description: str = ''

    @property
    def is_label(self) -> bool:
        """True for the single-label task a text falls back to (hold the label, free nothing)."""
        return self.name.startswith(LABEL_TASK_PREFIX)


@dataclass
class TaskMatch:
    """How a text was understood: the task, its similarity, the closest phrasing, the runners-up."""

    text: str
    task: Task
    similarity: float
    phrasing: str
    alternatives: list = field(default_factory=list)   # [(task or label name, similarity)], best first

    def describe(self) -> str:
        """One line for logs and messages."""
        free = ', '.join(self.task.free) or 'nothing'
        return (f'{self.text!r} -> task {self.task.name} (similarity {self.similarity:.2f} to '
                f'{self.phrasing!r}): hold {", ".join(self.task.hold)}; keep free {free}')


class TaskError(ValueError):
    """A malformed task table (unknown label, duplicate phrasing, missing field)."""


def load_task_table(path: Path | str = TASKS_FILE, labels=SEEN_LABELS) -> dict:
    """Read and check a task table; return {name: Task}."""
    with open(path, 'rb') as handle:
        raw = tomllib.load(handle)
    tasks, owner = {}, {}
    for name, entry in raw.items():
        missing = {'hold', 'free', 'phrasings'} - entry.keys()
        if missing:
            raise TaskError(f'task {name!r} in {path}: missing {sorted(missing)}')
        unknown = sorted((set(entry['hold']) | set(entry['free'])) - set(labels))
        if unknown:
            raise TaskError(f'task {name!r} in {path}: unknown labels {unknown}; known: {list(labels)}')
        if not entry['hold']:
            raise TaskError(f'task {name!r} in {path}: needs at least one hold label')
        if set(entry['hold']) & set(entry['free']):
            raise TaskError(f'task {name!r} in {path}: a label cannot be both held and kept free')
        for text in [name.replace('_', ' ')] + list(entry['phrasings']):
            key = _normal(text)
            if key in owner and owner[key] != name:
                raise TaskError(f'phrasing {text!r} belongs to both {owner[key]!r} and {name!r}')
            owner[key] = name
        tasks[name] = Task(name, tuple(entry['hold']), tuple(entry['free']), tuple(entry['phrasings']),
                           entry.get('description', ''))
    return tasks


def label_task(label: str) -> Task:
    """Return the task of a bare training label: hold its region (the paper's rule), keep nothing free."""
    return Task(f'{LABEL_TASK_PREFIX}{label}', (label,), (), (label_to_text(label),),
                f'touch the {label_to_text(label)} region')


def _normal(text: str) -> str:
    return ' '.join(text.lower().replace('_', ' ').split())


class TaskResolver:
    """Map free texts to tasks through a sentence encoder (anything with ``encode(texts)``)."""

    def __init__(self, encoder, tasks: dict | None = None, labels=SEEN_LABELS,
                 min_task_similarity: float = DEFAULT_MIN_TASK_SIMILARITY,
                 min_label_similarity: float = DEFAULT_MIN_LABEL_SIMILARITY):
        """Embed every task phrasing and label once."""
        self.tasks = tasks if tasks is not None else load_task_table(labels=labels)
        self.encoder = encoder
        self.labels = [label for label in labels if label != NONE_LABEL]
        self.min_task_similarity = min_task_similarity
        self.min_label_similarity = min_label_similarity
        self._phrases = [(name, text) for name, task in self.tasks.items()
                         for text in (name.replace('_', ' '),) + task.phrasings]
        self._phrase_vectors = encoder.encode([text for _, text in self._phrases])
        self._label_vectors = encoder.encode(self.labels)

    def embedding_texts(self) -> list:
        """Every text the resolver embeds (a checkpoint's cache carries them)."""
        return [text for _, text in self._phrases] + list(self.labels)

    def candidates(self, text: str) -> list:
        """Return [(Task, similarity, closest phrasing)] for every task and label, best first."""
        key = _normal(text)
        vector = self.encoder.encode([key])[0]
        by_task = {}
        for (name, phrase), similarity in zip(self._phrases, self._phrase_vectors @ vector):
            similarity = 1.0 if _normal(phrase) == key else float(similarity)
            if name not in by_task or similarity > by_task[name][1]:
                by_task[name] = (self.tasks[name], similarity, phrase)
        for label, similarity in zip(self.labels, self._label_vectors @ vector):
            similarity = 1.0 if _normal(label) == key else float(similarity)
            by_task[LABEL_TASK_PREFIX + label] = (label_task(label), similarity, label_to_text(label))
        return sorted(by_task.values(), key=lambda entry: -entry[1])

    def resolve(self, text: str) -> TaskMatch:
        """Return the task ``text`` means, or raise TaskRefused naming the nearest candidates."""
        if not text or not text.strip():
            raise TaskRefused('the task text is empty; say what the grasp is for, e.g. "pour" or '
                              '"hand it over"')
        ranked = self.candidates(text)
        alternatives = [(task.name, round(similarity, 3)) for task, similarity, _ in ranked[:4]]
        best_task = next((entry for entry in ranked if not entry[0].is_label), None)
        best_label = next((entry for entry in ranked if entry[0].is_label), None)
        # A tie (a label that is also a task's phrasing, such as "cut") goes to the task; the tolerance
        # absorbs the rounding of two matrix products over the same embedding.
        if best_task and best_task[1] >= self.min_task_similarity and best_task[1] >= best_label[1] - 1e-5:
            return TaskMatch(text, best_task[0], best_task[1], best_task[2], alternatives)
        if best_label and best_label[1] >= self.min_label_similarity:
            return TaskMatch(text, best_label[0], best_label[1], best_label[2], alternatives)
        if best_task and best_task[1] >= self.min_task_similarity:
            return TaskMatch(text, best_task[0], best_task[1], best_task[2], alternatives)
        nearest = ', '.join(f'{name} ({similarity:.2f})' for name, similarity in alternatives[:3])
        raise TaskRefused(f'text {text!r} matches no known task or affordance well enough: nearest '
                          f'{nearest}; a task needs similarity >= {self.min_task_similarity:.2f}, a label >= '
                          f'{self.min_label_similarity:.2f} (tasks: {", ".join(sorted(self.tasks))})')


def group_scores(probabilities: np.ndarray, labels, task: Task) -> tuple:
    """Per-point (hold, free) scores from (N, L) label probabilities, in [0, 1].

    A point's hold score is its most likely hold label's probability over its most likely label's, the
    same ratio as the single-label score: 1 exactly where a hold label is the arg-max (the network's
    labelling of the point), 0.5 where the best hold label is half as likely as the winner. The free score
    likewise (zeros when the task keeps nothing free). Pooling the probabilities of a group instead would
    let two middling labels outvote the winner: the network's softmax is flat (0.2-0.4 where a label wins).
    """
    index = {label: i for i, label in enumerate(labels)}
    best = np.maximum(probabilities.max(axis=1), 1e-12)
    hold = probabilities[:, [index[label] for label in task.hold]].max(axis=1) / best
    free = (probabilities[:, [index[label] for label in task.free]].max(axis=1) / best if task.free
            else np.zeros(len(probabilities)))
    return hold.astype(np.float32), free.astype(np.float32)
