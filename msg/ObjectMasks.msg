# Instance segmentation of one colour image: header.stamp = the image's stamp.
std_msgs/Header header
sensor_msgs/Image labels       # 16UC1, 0 = no object, otherwise ObjectInstance.id
ObjectInstance[] instances
float32 latency_ms             # image stamp to publication
