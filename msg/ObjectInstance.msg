# One segmented object instance of an ObjectMasks message.
uint8 GROUP_STATIC=0
uint8 GROUP_MOVABLE=1
uint8 GROUP_PRIOR_DYNAMIC=2

uint16 id            # label value in ObjectMasks.labels
int16 class_id       # COCO class index, -1 if none
string class_name
float32 score
int32[4] box         # x, y, width, height in pixels
uint32 area          # mask pixels
uint8 group
