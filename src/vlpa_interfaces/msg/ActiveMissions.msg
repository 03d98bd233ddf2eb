# The missions the mission node is running: latched on `mission/active`, republished whenever a
# mission starts or ends. A node that (re)starts works on latched stage messages from before its
# start only when their mission is listed here.

std_msgs/Header header
string[] mission_ids
