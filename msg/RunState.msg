# Progress of a run, for operator tools (docs/architecture.md 11).
uint8 STARTED=0
uint8 PROGRESS=1
uint8 COMPLETED=2
uint8 FAILED=3

std_msgs/Header header
uint8 state
uint32 frames_done
uint32 frames_total
string dataset          # folder or bag being played
string[] output_paths   # files written on completion
string message          # human-readable detail (error cause on FAILED)
