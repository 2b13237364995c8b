"""TaskSegmentation <-> dexgrasp_msgs/AffordanceMap: the one place the map message is built."""
import numpy as np
from dexgrasp_hands.cloud_msgs import xyz_to_cloud
from dexgrasp_msgs.msg import AffordanceMap

from .segmenter import TaskSegmentation
from .tasks import TASK_REGION_THRESHOLD


def task_map_message(result: TaskSegmentation, points: np.ndarray, header, text: str) -> AffordanceMap:
    """Build the AffordanceMap of one task segmentation: fields score, hold, free on every input point."""
    message = AffordanceMap()
    message.header = header
    message.label = text
    message.cloud = xyz_to_cloud(points, header, extra_fields={
        'score': result.scores, 'hold': result.hold, 'free': result.free})
    message.threshold = float(result.threshold)
    message.task_threshold = float(TASK_REGION_THRESHOLD)
    message.nearest_labels = list(result.label_match.labels)
    message.nearest_similarities = [float(s) for s in result.label_match.similarities]
    task = result.task
    message.task = task.task.name
    message.task_similarity = float(task.similarity)
    message.task_phrasing = task.phrasing
    message.hold_labels = list(task.task.hold)
    message.free_labels = list(task.task.free)
    message.nearest_tasks = [name for name, _ in task.alternatives]
    message.nearest_task_similarities = [float(similarity) for _, similarity in task.alternatives]
    return message
