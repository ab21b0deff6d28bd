# description: a car that is not black
def find_eoi(frame, query):
    """Cars located in 3D with colour distributions; small, far boxes are skipped."""
    detections = [d for d in find(frame, query.object_name) if d.width * d.height >= 40]
    track_ids = {t.detection: t.id for t in track(frame, detections)}
    candidates = []
    for detection in detections:
        try:
            point = project_to_3d(frame, segment(frame, detection))
        except ToolError:
            continue
        colors = classify_object_attributes(frame, detection, list(query.colors))
        candidates.append(Candidate(detection, point, colors=colors, track_id=track_ids.get(detection)))
    return candidates
