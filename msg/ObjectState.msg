# Motion state of one segmented object in a keyframe (docs/architecture.md 5).
uint8 UNKNOWN=0
uint8 STATIC=1
uint8 MOVING=2

uint16 label          # value in Keyframe.labels
int32 track_id        # the same physical object in every frame, -1 if not followed
string class_name
uint8 group           # ObjectInstance.GROUP_*
uint8 state           # UNKNOWN / STATIC / MOVING
float32 outlier_ratio # share of outlier matches at the last decision, -1 when none yet
int32[4] box          # x, y, width, height in pixels
