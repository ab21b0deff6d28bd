# description: an SUV
def find_eoi(frame, query):
    """Cars with type distributions, located from the box centre when the mask has no depth."""
    candidates = []
    for detection in find(frame, query.object_name):
        try:
            point = project_to_3d(frame, segment(frame, detection))
        except ToolError:
            try:
                point = project_to_3d(frame, detection, "bbox_center")
            except ToolError:
                continue
        types = classify_object_types(frame, detection, list(query.types))
        candidates.append(Candidate(detection, point, types=types))
    return candidates
