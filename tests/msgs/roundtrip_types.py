"""Every interface of dexgrasp_msgs, by name, for the round-trip test."""
from dexgrasp_msgs import action, msg, srv

MESSAGE_TYPES = {
    'Grasp': msg.Grasp, 'GraspArray': msg.GraspArray, 'GraspQuality': msg.GraspQuality,
    'AffordanceMap': msg.AffordanceMap, 'StageTiming': msg.StageTiming,
    'SampleGraspsRequest': srv.SampleGrasps.Request, 'SampleGraspsResponse': srv.SampleGrasps.Response,
    'ValidateGraspsRequest': srv.ValidateGrasps.Request,
    'ValidateGraspsResponse': srv.ValidateGrasps.Response,
    'SegmentAffordanceRequest': srv.SegmentAffordance.Request,
    'SegmentAffordanceResponse': srv.SegmentAffordance.Response,
    'PlanFunctionalGraspRequest': srv.PlanFunctionalGrasp.Request,
    'PlanFunctionalGraspResponse': srv.PlanFunctionalGrasp.Response,
    'PlanFunctionalGraspGoal': action.PlanFunctionalGrasp.Goal,
    'PlanFunctionalGraspResult': action.PlanFunctionalGrasp.Result,
    'PlanFunctionalGraspFeedback': action.PlanFunctionalGrasp.Feedback,
}
SERVICES = {'sample_grasps': srv.SampleGrasps, 'validate_grasps': srv.ValidateGrasps,
            'segment_affordance': srv.SegmentAffordance, 'plan_functional_grasp': srv.PlanFunctionalGrasp}
ACTION = action.PlanFunctionalGrasp
