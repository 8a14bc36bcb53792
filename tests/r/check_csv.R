# Checks a tiltlog CSV the way an analyst's R session would see it: plain read.csv(), no options.
#
#   Rscript tests/r/check_csv.R DATA.csv SPEC.csv ROWS
#
# SPEC.csv (itself read with read.csv) has one row per expected column, in order:
#   name   the column name read.csv must report (unchanged by check.names)
#   class  the class R must give it: numeric, integer, character or logical
#   na     how many NA values it must hold (-1: do not check)
# ROWS is the expected number of data rows. A table of samples (it has a time_s column) must
# have time_s first, strictly increasing; a table without one (replay's .configs.csv) is checked
# for names, classes and NA only. Prints a short JSON summary (time_s: first and last, or null);
# any failure stops with a message and exit status 1.

args <- commandArgs(trailingOnly = TRUE)
if (length(args) != 3) {
  stop("usage: Rscript check_csv.R DATA.csv SPEC.csv ROWS")
}
fail <- function(...) {
  message("check_csv.R: ", ...)
  quit(status = 1)
}

data <- read.csv(args[[1]])
spec <- read.csv(args[[2]], stringsAsFactors = FALSE)
rows <- as.integer(args[[3]])

if (!identical(names(data), spec$name)) {
  fail("names differ: got [", paste(names(data), collapse = ","), "], expected [",
       paste(spec$name, collapse = ","), "]")
}
if (nrow(data) != rows) {
  fail("expected ", rows, " rows, got ", nrow(data))
}
classes <- vapply(data, function(col) class(col)[[1]], character(1))
wrong <- classes != spec$class
if (any(wrong)) {
  fail("classes differ: ", paste(sprintf("%s is %s, not %s", spec$name[wrong], classes[wrong],
                                         spec$class[wrong]), collapse = "; "))
}
na_counts <- vapply(data, function(col) sum(is.na(col)), numeric(1))
checked <- spec$na >= 0
bad_na <- checked & na_counts != spec$na
if (any(bad_na)) {
  fail("NA counts differ: ", paste(sprintf("%s has %d, not %d", spec$name[bad_na],
                                           as.integer(na_counts[bad_na]), spec$na[bad_na]),
                                   collapse = "; "))
}
has_time <- "time_s" %in% names(data)
if (has_time && names(data)[[1]] != "time_s") {
  fail("the first column is ", names(data)[[1]], ", not time_s")
}
if (has_time && nrow(data) > 1 && !all(diff(data$time_s) > 0)) {
  fail("time_s is not strictly increasing")
}

json_str <- function(x) paste0('"', x, '"')
time_range <- if (has_time && nrow(data) > 0) {
  sprintf("[%s, %s]", format(data$time_s[[1]], digits = 15),
          format(data$time_s[[nrow(data)]], digits = 15))
} else {
  "null"
}
cat(sprintf(
  '{"rows": %d, "columns": %d, "time_s": %s, "classes": {%s}, "na": {%s}}\n',
  nrow(data), ncol(data), time_range,
  paste(json_str(names(data)), json_str(classes), sep = ": ", collapse = ", "),
  paste(json_str(names(data)), as.integer(na_counts), sep = ": ", collapse = ", ")
))
