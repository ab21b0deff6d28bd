# description: a white sedan
def find_eoi(frame, query):
    """Every car, located in 3D, with colour and type distributions and its track id."""
    detections = find(frame, query.object_name)
    track_ids = {t.detection: t.id for t in track(frame, detections)}
    candidates = []
    for detection in detections:
        try:
            point = project_to_3d(frame, segment(frame, detection))
        except ToolError:
            continue
        colors = classify_object_attributes(frame, detection, list(query.colors))
        types = classify_object_types(frame, detection, list(query.types))
        candidates.append(Candidate(detection, point, colors, types, track_ids.get(detection)))
    return candidates
