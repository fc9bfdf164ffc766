// SPDX-License-Identifier: GPL-3.0-or-later
// The run panel's archive dialogs (docs/archive.md): login / registration,
// the run catalogue, and the audit log for administrators.
#pragma once

#include <QDialog>

#include "geoyolo_slam/rviz/archive_link.h"

class QCheckBox;
class QLabel;
class QLineEdit;
class QTableWidget;

namespace geoyolo::rviz_panel {

/// Name and password (hidden); Log in, or Register (the first account of an
/// archive becomes its administrator). A refusal stays in the dialog.
class LoginDialog : public QDialog {
  Q_OBJECT
 public:
  LoginDialog(ArchiveLink& link, QWidget* parent = nullptr);
  /// For the tests: fill the fields and press a button.
  void fill(const QString& name, const QString& password);
  QString errorText() const;
 public Q_SLOTS:
  void logIn();
  void registerAccount();

 private:
  void attempt(bool create);
  ArchiveLink& link_;
  QLineEdit *name_ = nullptr, *password_ = nullptr;
  QLabel* error_ = nullptr;
};

/// The catalogue: every run with its status, start, mode, account, ATE and
/// outputs; administrators delete (into the trash).
class RunsDialog : public QDialog {
  Q_OBJECT
 public:
  RunsDialog(ArchiveLink& link, QWidget* parent = nullptr);
  int rows() const;
  QString errorText() const;
 public Q_SLOTS:
  void refresh();
  void deleteSelected();

 private:
  ArchiveLink& link_;
  QTableWidget* table_ = nullptr;
  QCheckBox* trash_ = nullptr;
  QLabel* error_ = nullptr;
};

/// The audit log, filtered by time, account and action; CSV export.
class AuditDialog : public QDialog {
  Q_OBJECT
 public:
  AuditDialog(ArchiveLink& link, QWidget* parent = nullptr);
  int rows() const;
  QString errorText() const;
  void setFilter(const QString& since, const QString& account, const QString& action);
  /// The shown lines as CSV to `path` (atomically); "" or the error.
  QString exportCsv(const QString& path);
 public Q_SLOTS:
  void refresh();
  void browseExport();

 private:
  archive::AuditFilter filter() const;
  ArchiveLink& link_;
  QLineEdit *since_ = nullptr, *account_ = nullptr, *action_ = nullptr;
  QTableWidget* table_ = nullptr;
  QLabel* error_ = nullptr;
  std::vector<archive::AuditEntry> shown_;
};

}  // namespace geoyolo::rviz_panel
