cores: 2
scheduler: greedy
printshellcmds: false
rerun-incomplete: true
keep-going: false
latency-wait: 5
