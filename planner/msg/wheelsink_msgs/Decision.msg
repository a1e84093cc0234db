# A change of one soil segment's decision (planner.onboard.DecisionEvent): the frame at which the
# onboard chain first announced a verdict on the segment, lost it, announced it again or flipped it.
std_msgs/Header header
uint32 frame
uint32 segment
string kind                   # decided, lost, redecided or flipped
string verdict                # GO or NO_GO (lost: the verdict it had)
float64 x_m                   # carriage position at the frame, m (NaN where not logged)
float64 p_go                  # P(go) at the frame (NaN on a lost frame without an assessment)
string reason                 # why a lost event; empty otherwise
