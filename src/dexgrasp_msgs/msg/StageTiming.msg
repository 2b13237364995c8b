# Wall time of one pipeline stage.

string stage      # sample, validate, segment, select
float64 seconds
