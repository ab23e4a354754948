# The verdict for one gear, or for a gear pair when the tooth counts are equal (a 1:1 pair: the
# two gears turn in lock step, so their once-per-turn signatures cannot be told apart).

string FAULT_HEALTHY=healthy
string FAULT_INDEX_ERROR=index_error
string FAULT_RUNOUT=runout
string FAULT_BOTH=index_error+runout

string target                     # 'gear_1', 'gear_2' or 'pair'
bool per_pair                     # true when target is the pair (1:1 ratio)
string fault                      # one of the FAULT_* constants
bool index_error_detected
float64 index_error_score         # [1] decision score; detected when score >= 1
bool runout_detected
float64 runout_score              # [1] decision score; detected when score >= 1
string[] feature_names            # the features behind the scores (and the metrics)
float64[] feature_values          # same length as feature_names, in the units the docs give
