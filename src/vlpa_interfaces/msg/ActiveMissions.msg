# The missions the mission node is running: latched on `mission/active`, republished whenever a
# mission starts or ends. A node that (re)starts works on latched stage messages from before its
# start only when their mission is listed here. A message of a mission in `abandoned_ids` is
# never worked on, however late it comes (the output of a stage that stalled past its mission's
# end).

std_msgs/Header header
string[] mission_ids
string[] abandoned_ids  # the latest missions ended unfinished (failed, timed out, canceled)
