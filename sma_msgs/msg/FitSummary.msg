# Summary of one identification run, on /sma/identification/summary.

std_msgs/Header header
string record                   # record file or bag directory
string[] effects                # effects of the fitted model
string[] parameter_names
float64[] parameter_values      # SI units as in the report
string[] channels
float64[] fit_percent           # held-out fit %, one per channel
float64 bic
string missing_effect           # verdict ("" = none worth its parameters)
string confidence               # high | medium | low
string report_path              # directory holding report.json, plots and report.html
